# Joint rate command of the 3-link arm: u_mp = Theta' = [th1', th2', th3']^T (paper Eq. 26), from the
# manipulator's kinematic controller to the arm board.
std_msgs/Header header    # stamp: the stamp of the sensor sample the command was computed from

float64[3] velocity       # [rad/s] th1', th2', th3'

bool saturated            # a joint rate hit its limit and the vector was scaled down
bool near_singular        # |sin th2| below the threshold: damped least squares was used
bool safe_stop            # true: zero command issued because of a fault (stale/invalid input, e-stop)
