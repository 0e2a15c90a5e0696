"""In-process closed loop: converges on the default scenario, is deterministic, keeps the lockstep
one-step feedback delay, and stops safely on lost contact."""
import importlib
import math
import sys

if getattr(sys.modules.get('wmm_sim'), '__file__', None) is None:   # see test_seams.py
    sys.modules.pop('wmm_sim', None)
    importlib.import_module('wmm_sim')

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from wmm_sim.closed_loop import ClosedLoop, run, run_with_metrics  # noqa: E402
from wmm_sim.metrics import claims_table, compute_metrics, paper_claims  # noqa: E402
from wmm_sim.plant import PlantState  # noqa: E402
from wmm_sim.scenario import Scenario  # noqa: E402
from wmm_sim.series import SIGNALS, validate_series  # noqa: E402


def test_default_scenario_converges_and_tracks_at_the_welding_speed():
    sc = Scenario()
    series, m = run_with_metrics(sc)
    assert validate_series(series) == int(sc.duration_s * sc.control_rate_hz) + 1
    assert series['t'][-1] == pytest.approx(sc.duration_s)
    print(f"\ndefault scenario: {m['sim_time_s']:.0f} s simulated in {m['wall_time_s']:.2f} s wall "
          f"(real-time factor {m['real_time_factor']:.0f}x)\n{claims_table(paper_claims(m))}")
    assert m['converge_time_s'] is not None and m['converge_time_s'] <= 3.0
    assert m['ee_speed_mm_s']['mean'] == pytest.approx(7.5, abs=0.25)
    assert m['posture_error_max_deg'] <= 10.0
    assert abs(m['e5_final_mm']) < 0.5
    assert not series['safe_stop'].any() and series['e_valid'].all()
    # starting errors are the IC, measured within the ADC resolution
    assert (series['e1_true'][0], series['e2_true'][0]) == pytest.approx((0.004, 0.006), abs=1e-9)
    assert series['e3'][0] == pytest.approx(math.radians(-15.0), abs=math.radians(0.05))
    # the torch moved along the seam by about v_R * duration
    assert series['s_R'][-1] - series['s_R'][0] == pytest.approx(0.0075 * sc.duration_s, rel=0.03)


def test_two_runs_are_identical_and_the_seed_matters():
    sc = Scenario(duration_s=6.0, disturbance='bounded_random', seed=3)
    a, b = run(sc), run(sc)
    for k in SIGNALS:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert compute_metrics(a, sc) == compute_metrics(b, sc)
    c = run(Scenario(duration_s=6.0, disturbance='bounded_random', seed=4))
    assert not np.array_equal(a['tau_rw'], c['tau_rw'])


def test_each_controller_sees_the_others_previous_output():
    loop = ClosedLoop(Scenario(duration_s=1.0, sensors='ideal'))
    seen_motion, seen_rates = [], []
    m_step, p_step = loop.manipulator.step, loop.platform.step

    def manip(e, theta, v_P, w_P, dt, **kw):
        seen_motion.append((v_P, w_P))
        return m_step(e, theta, v_P, w_P, dt, **kw)

    def plat(theta, theta_dot, v_P, w_P, dt, **kw):
        seen_rates.append(tuple(theta_dot))
        return p_step(theta, theta_dot, v_P, w_P, dt, **kw)
    loop.manipulator.step, loop.platform.step = manip, plat
    s = loop.run()
    est = list(zip(s['v_P_est'], s['w_P_est']))
    rates = list(zip(s['th1_dot'], s['th2_dot'], s['th3_dot']))
    assert seen_motion[0] == (0.0, 0.0) and seen_rates[0] == (0.0, 0.0, 0.0)   # nothing yet at k = 0
    assert seen_motion[1:] == est[:-1]           # manipulator at k: platform motion of k-1
    assert seen_rates[1:] == rates[:-1]          # platform at k: arm command of k-1
    assert any(v != 0.0 for v, _ in est)


def test_lost_contact_gives_safe_zero_commands_and_recovers():
    loop = ClosedLoop(Scenario(duration_s=2.0))
    for _ in range(50):
        loop.step()
    good = loop.plant.state
    # shove the platform 60 mm to the right: the roller can no longer reach the wall
    phi = good.Phi
    moved = PlantState(**{**good.__dict__, 'X': good.X + 0.06 * math.sin(phi), 'Y': good.Y - 0.06 * math.cos(phi)})
    loop.plant.set_state(moved)
    row = loop.step()
    assert row['safe_stop'] and not row['e_valid'] and not row['in_contact']
    assert (row['tau_rw'], row['tau_lw']) == (0.0, 0.0)
    assert (row['th1_dot'], row['th2_dot'], row['th3_dot']) == (0.0, 0.0, 0.0)
    assert any('no contact' in f or 'stop' in f for f in loop.faults)
    loop.plant.set_state(PlantState(**{**loop.plant.state.__dict__, 'X': good.X, 'Y': good.Y}))
    # contact again: each controller follows the other's safe stop of k-1 (as the nodes do), so they
    # come back one after the other: first the arm (the platform's stop of k-1 was following), then
    # the platform
    row = loop.step()
    assert row['e_valid'] and row['safe_stop'] and (row['tau_rw'], row['tau_lw']) == (0.0, 0.0)
    row = loop.step()
    assert (row['tau_rw'], row['tau_lw']) == (0.0, 0.0)
    assert any(v != 0.0 for v in (row['th1_dot'], row['th2_dot'], row['th3_dot']))
    row = loop.step()
    assert not row['safe_stop'] and row['e_valid'] and row['tau_rw'] != 0.0


def test_platform_stops_with_the_arm_frozen_off_its_posture():
    """Issue 14, finding 1, the closed-loop run-away: the arm frozen 0.1 rad off its good posture (its
    controller in safe stop). The platform ignored the arm's safe stop, the posture errors stayed
    constant and the sliding mode kept accelerating (2.16 m/s, 4.8 rad/s after 10 s). Now the platform
    follows the arm's safe stop: zero torques from the first step after it, the platform stays put."""
    loop = ClosedLoop(Scenario(duration_s=10.0))
    st = loop.plant.state
    th = st.theta
    loop.plant.set_state(PlantState(**{**st.__dict__, 'theta': (th[0] + 0.1, th[1], th[2])}))

    def frozen(*a, **kw):
        raise ValueError('arm controller in safe stop (test: frozen arm)')
    loop.manipulator.step = frozen
    s = loop.run()
    assert all(s['safe_stop'])
    assert all(s['tau_rw'][1:] == 0.0) and all(s['tau_lw'][1:] == 0.0)   # within one period
    assert max(abs(s['v_P'])) < 0.01 and max(abs(s['w_P'])) < 0.1, (max(abs(s['v_P'])), max(abs(s['w_P'])))


@pytest.mark.parametrize('kw', [dict(control_rate_hz=1000.0, duration_s=4.0),
                                dict(control_rate_hz=50.0, duration_s=4.0, ic='text', seam='arc_0p5m'),
                                dict(sensors='delayed', servo='lag', duration_s=4.0, seam='s_curve')])
def test_other_rates_modes_and_seams_run_and_converge(kw):
    sc = Scenario(**kw)
    series, m = run_with_metrics(sc)
    print(f"\n{sc.name}: real-time factor {m['real_time_factor']:.0f}x, converged at {m['converge_time_s']}")
    assert validate_series(series) == int(round(sc.duration_s * sc.control_rate_hz)) + 1
    assert m['converge_time_s'] is not None and m['converge_time_s'] < 3.5
