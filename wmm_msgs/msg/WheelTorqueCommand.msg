# Wheel motor torque command tau = [tau_rw, tau_lw]^T (paper Eq. 10/13), from the platform's
# sliding-mode controller to the motor board.
std_msgs/Header header    # stamp: the stamp of the sensor sample the command was computed from

float64 right_torque      # [N m] tau_rw
float64 left_torque       # [N m] tau_lw

bool saturated            # a torque hit its limit
bool safe_stop            # true: zero command issued because of a fault (stale/invalid input, e-stop)
