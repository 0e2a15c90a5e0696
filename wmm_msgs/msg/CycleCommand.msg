std_msgs/Header header   # stamp t_k: computed from the sensor samples stamped t_k
bool enable              # false: hold the arm still and the platform stopped (status 'idle', not a fault)
uint32 cycle_id          # increments with every accepted weld goal; a NEW cycle_id re-arms a
                         # controller latched by a fault (like an explicit reset)
float64 v_r              # [m/s] reference speed along the seam at t_k (ramped by the supervisor); < 0 while
                         # the reference backs up to re-strike a lost arc (phase arc_recovery, arc off)
string phase             # weld-cycle phase name (diagnostics only)
string checks            # idle: '' = every check passes (a goal sent now is accepted), else the failing
                         # check; the lockstep sim holds sim time for a goal only from a step with ''

# added fields: the running schedule's limits that the weld driver enforces at the last line
float64 post_flow_s      # [s] gas after an abnormal arc off (0 = the driver's own post_flow_s)
float64 max_standstill_s # [s] longest standstill of the platform in travel with the arc on (0 = the driver's)
