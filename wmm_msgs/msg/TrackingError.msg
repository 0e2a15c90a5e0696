# Torch tracking error E_T = [e1, e2, e3]^T in the torch frame (paper Eq. 18), measured by the touch
# sensor through Eq. 48 (or computed from poses in simulation ground truth).
std_msgs/Header header

float64 e1      # [m]   along the torch heading:   e1 = -r_r sin(e3)          (Eq. 48)
float64 e2      # [m]   lateral (left of heading): e2 = d_e + r_r cos(e3)     (Eq. 48)
float64 e3      # [rad] heading error Phi_R - Phi_E: e3 = angle(O1E, O1O3) - pi/2

bool valid      # false: the sensor is out of range (lost contact) or faulted; do not chase it
