# What the welding power source's I/O should do (issue 13, shared design): published by the weld
# supervisor as a stream (>= 10 Hz; the weld driver drops arc and gas after its command_timeout_s
# without one), read by weld_driver (robot) / wmm_sim (sim). After an e-stop or a stale stream the
# driver keeps both off until a command with arc_on = false re-arms it.
std_msgs/Header header

bool gas_on                   # shielding-gas valve open
bool arc_on                   # arc contactor closed (the power source's trigger)

# added fields: the procedure's setpoints (the schedule's), sent to the power source with the command
float64 current_setpoint      # [A] weld current the power source is set to (0 = its own setting)
float64 voltage_setpoint      # [V] arc voltage the power source is set to (0 = its own setting)
