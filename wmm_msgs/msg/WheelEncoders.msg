# Wheel encoder readings of the two driving wheels (paper Sec. 1: rotation encoders).
std_msgs/Header header

uint32 sequence           # board sample counter (wraps)
int64 right_ticks         # accumulated encoder count of the right wheel (forward positive)
int64 left_ticks          # accumulated encoder count of the left wheel (forward positive)
uint32 ticks_per_rev      # encoder counts per wheel revolution

float64 right_speed       # [rad/s] omega_rw, estimated from the counts
float64 left_speed        # [rad/s] omega_lw, estimated from the counts

bool valid                # false: the board reports a hardware fault (issue 14): not a reading, stop;
                          # ticks are then held at the last valid count, speeds NaN. Publishers set it
                          # true for every good reading (default false: a forgetful publisher stops)
