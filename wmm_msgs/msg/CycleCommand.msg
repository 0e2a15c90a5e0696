# The weld cycle's command to both controllers (issue 13/14, shared design): may they move, and how
# fast does the reference point run along the seam. Topic /wmm/cycle, publisher weld_supervisor.
std_msgs/Header header   # stamp t_k: computed from the sensor samples stamped t_k
bool enable              # false: hold the arm still and the platform stopped (status 'idle', not a fault)
uint32 cycle_id          # increments with every accepted weld goal; a NEW cycle_id re-arms a
                         # controller latched by a fault (like an explicit reset)
float64 v_r              # [m/s] reference speed along the seam at t_k (ramped by the supervisor)
string phase             # weld-cycle phase name (diagnostics only)
