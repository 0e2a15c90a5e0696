# Gas valve and arc contactor command to the weld board (shared design). Topic /wmm/weld/command,
# publisher weld_supervisor, subscriber weld_driver (robot) / wmm_sim (sim).
std_msgs/Header header
bool gas_on              # shielding gas valve open
bool arc_on              # arc contactor closed (the power source strikes the arc)
