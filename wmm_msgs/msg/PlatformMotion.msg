# Platform motion estimate (v_P, w_P) from the wheel encoders, with its validity: the platform
# controller's feedback into the manipulator controller (Fig. 8). Replaces geometry_msgs/TwistStamped so
# that a stale or faulted estimate is never passed on as a fresh one.
std_msgs/Header header    # stamp: the stamp of the sensor sample the estimate was computed from

float64 v                 # [m/s]   v_P, forward speed of the wheel axle centre P
float64 w                 # [rad/s] w_P, yaw rate of the platform

bool valid                # false: the estimate is not from a fresh, sane encoder reading at this stamp
                          # (stale/missing/implausible encoders, estimator restarted); do not use v, w
bool safe_stop            # true: the platform controller is in safe stop because of ITS OWN fault
                          # (latched; the reason is on /diagnostics); false while it only follows the
                          # arm's safe_stop. The manipulator controller stops while this is true.
