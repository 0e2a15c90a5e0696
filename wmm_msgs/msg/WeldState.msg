# State of the weld board beside the power source (shared design). Topic /wmm/weld/state,
# publisher weld_driver (robot) / wmm_sim (sim), subscriber weld_supervisor.
std_msgs/Header header
uint32 sequence          # board sample counter (wraps)
uint32 device_time_us    # board clock at sampling [us] (wraps)
bool gas_on              # gas valve output on
bool arc_on              # arc contactor closed
bool arc_established     # the power source's "arc established" input
float64 current          # [A] weld current read back
float64 voltage          # [V] arc voltage read back
bool valid               # false: the sample is unusable
bool board_fault         # the board reports a fault (watchdog tripped, output fault)
