# Platform tracking error E_mb = [e4, e5, e6]^T (paper Eq. 32, corrected signs), its rates, and the
# sliding-mode controller state (Eq. 34-35). Published by the platform controller.
std_msgs/Header header

float64 e4        # [m]   x_E            (torch x in the platform frame; good posture: 0)
float64 e5        # [m]   y_E - D        (torch y in the platform frame minus D)
float64 e6        # [rad] th1 + th2 + th3 - pi/2
float64 e4_dot    # [m/s]
float64 e5_dot    # [m/s]
float64 e6_dot    # [rad/s]

float64 s1        # sliding surface s1 = e4' + k4 e4                 (Eq. 34) [m/s]
float64 s2        # sliding surface s2 = e6' + k6 e6 + k5 psi(e6) e5  (Eq. 34) [rad/s]
float64 psi       # bounding function psi(e6) in {0, 1} with hysteresis (Eq. 35)
