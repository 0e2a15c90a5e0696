# One weld cycle's quality record (wmm_control.weld_record), announced by the weld supervisor on
# /wmm/weld/record (latched: transient local, keep last 1) when the record is opened and when the cycle
# ends. The record itself is the JSON file `path`; this carries what rebuilds it from recorded topics.
std_msgs/Header header        # stamp: the cycle's step that opened / finished the record
uint32 cycle_id               # the cycle (CycleCommand.cycle_id) the record belongs to
string name                   # the record's file name (weld_<robot>_<date>_c<cycle_id>.json)
string path                   # where the supervisor writes it ('' = not written: no records_dir)
bool done                     # false: the cycle runs (the file grows); true: final
string outcome                # COMPLETED, CANCELLED or ABORTED once done, else ''
string reason                 # why the cycle ended
string verdict                # PASS, FLAGGED or INCOMPLETE (INCOMPLETE while running)
float64 heat_input_mean       # [kJ/mm] mean heat input over the steady travel (0: none)
# the stretches outside a window, in distance order (one index across the four arrays, as JointState)
string[] flagged_quantity     # current, voltage, travel_speed or heat_input
float64[] flagged_start_m     # [m] along the seam from where the arc was established
float64[] flagged_end_m       # [m] the end of the stretch's last millimetre
float64[] flagged_worst       # the value farthest outside the window [A, V, mm/s or kJ/mm]
float64 travel_speed          # [m/s] the goal's travel speed (the steady travel the windows check)
string procedure              # JSON: the procedure the record checks against (weld_record.Procedure)
string meta                   # JSON: the record's identity (name, robot, cycle_id, date)
