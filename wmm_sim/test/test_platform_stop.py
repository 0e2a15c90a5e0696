"""The end of a weld with the paper's gains (Table 1) at make sim's 100 Hz: the travel reference ramps
down to rest as the weld cycle's ramp_down does, and the platform must stop as crater_fill requires
(a measured speed below the schedule's stopped_speed within its stop_timeout_s). Before the sampled
implementation of the sliding mode (the arm's lagged joint-rate feedback corrected, the boundary layer
the period can resolve) the platform ran in a limit cycle of +-150 mm/s at the torque limit, which the
arm hid from the torch until the travel had to stop: the cycle aborted 'travel did not stop within 3 s'.
"""
import numpy as np
import pytest

from wmm_control.weld_schedule import SCHEDULES
from wmm_sim.closed_loop import ClosedLoop
from wmm_sim.scenario import Scenario

SCHEDULE = SCHEDULES['default']


@pytest.mark.parametrize('profile', ['paper', 'production'])
def test_the_platform_stops_at_the_end_of_travel(profile):
    rate, t_stop, v = 100.0, 8.0, 0.0075
    sc = Scenario(seam='straight_arc_1m', duration_s=t_stop + 4.0, profile=profile, ic='table2',
                  control_rate_hz=rate, sensors='quantised', disturbance='none')
    loop = ClosedLoop(sc)
    T = 1.0 / rate
    v_r, at_rest, after = v, None, []
    while loop.k < loop.n_steps:
        if loop.t >= t_stop:
            v_r = max(0.0, v_r - SCHEDULE.deceleration * T)
        loop.manipulator.set_reference_speed(v_r)
        row = loop.step()
        if at_rest is None and v_r == 0.0:
            at_rest = row['t']
        if at_rest is not None:
            after.append((row['t'] - at_rest, row['v_P_est'], row['v_P']))
    a = np.array(after)
    stopped = np.flatnonzero(np.abs(a[:, 1]) <= SCHEDULE.stopped_speed)
    assert len(stopped) and a[stopped[0], 0] < SCHEDULE.stop_timeout_s, \
        f'{profile}: the measured speed never fell below {SCHEDULE.stopped_speed * 1e3:g} mm/s'
    # no limit cycle: at rest the platform dithers by its sensors' counts (the paper's k6 = 150 on one
    # joint-encoder count: a few mm/s), far below the +-150 mm/s of the old limit cycle; and once it
    # has closed its posture error (k4 = 2 1/s: 1 s) it does not travel
    peak = float(np.max(np.abs(a[:, 2])))
    assert peak < 2 * v, f'{profile}: |v_P| up to {peak * 1e3:.1f} mm/s after the travel stopped'
    drift = float(np.mean(a[a[:, 0] >= 1.0, 2]))
    assert abs(drift) < SCHEDULE.stopped_speed, f'{profile}: still travelling at {drift * 1e3:.2f} mm/s'
