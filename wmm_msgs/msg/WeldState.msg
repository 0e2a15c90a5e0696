# The welding power source as the weld board reads it (issue 13, shared design): published by
# weld_driver (robot, one per board sample) / wmm_sim (sim), read by the weld supervisor.
std_msgs/Header header        # stamp: when the board took the sample (device clock on the ROS clock)

uint32 sequence               # board sample counter (wraps); gaps mean lost samples
uint32 device_time_us         # board clock at sampling [us] (wraps)

bool gas_on                   # gas valve open (relay state on the board)
bool arc_on                   # arc contactor closed (relay state on the board)
bool arc_established          # the power source's "arc established" input (current flowing)
float64 current               # [A] weld current read-back (0 when valid is false)
float64 voltage               # [V] arc voltage read-back (0 when valid is false)
bool valid                    # false: read-back out of range (e.g. ADC full-scale mismatch)
bool board_fault              # the board latched a fault: the arc went out with the contactor closed

# added fields
bool gas_flow                 # the gas flow switch sees flow
bool watchdog                 # the board's watchdog opened both relays (no command from the host in time)
bool command_blocked          # the driver holds arc and gas off (e-stop, stale command, not re-armed)
string reason                 # why command_blocked (or why not valid); empty otherwise
