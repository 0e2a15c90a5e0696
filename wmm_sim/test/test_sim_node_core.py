"""SimCore (the sim node's ROS-free core): step protocol, stamps, the series and its late signals."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from wmm_sim.scenario import Scenario
from wmm_sim.series import SIGNALS, validate_series
from wmm_sim.sim_core import (NS, Command, SimCore, command_from_messages, load_series, save_series,
                              stamp_ns)


def test_stamps_are_exact_integer_nanoseconds():
    assert stamp_ns(3, 300.0) == 10_000_000
    assert stamp_ns(300 * 3600, 300.0) == 3600 * NS          # no drift over an hour at 300 Hz
    assert [stamp_ns(k, 1000.0) for k in range(3)] == [0, 1_000_000, 2_000_000]


def test_rows_t0_to_tN_then_done():
    core = SimCore(Scenario(duration_s=0.1, control_rate_hz=50.0))
    assert core.n_steps == 5
    stamps = []
    while not core.done:
        s = core.sample()
        stamps.append(s.t_ns)
        core.apply(Command())
    assert stamps == [stamp_ns(k, 50.0) for k in range(6)]
    series = core.series()
    assert validate_series(series) == 6
    np.testing.assert_allclose(series['t'], np.arange(6) / 50.0)


def test_apply_without_sample_is_refused():
    core = SimCore(Scenario(duration_s=0.1))
    with pytest.raises(RuntimeError, match='without sample'):
        core.apply(Command())
    core.sample()
    core.apply(Command())
    with pytest.raises(RuntimeError):
        core.apply(Command())          # twice for one sample


def test_commands_are_applied_and_recorded():
    core = SimCore(Scenario(duration_s=0.5, control_rate_hz=100.0, sensors='ideal'))
    th0 = core.plant.theta
    cmd = Command(theta_dot=(0.1, 0.0, 0.0), tau=(0.02, 0.02))
    while not core.done:
        core.sample()
        core.apply(cmd)
    s = core.series()
    assert np.all(s['th1_dot'] == 0.1) and np.all(s['tau_rw'] == 0.02)
    # th1 integrated 0.1 rad/s over 0.5 s (the last row is recorded, not integrated)
    assert s['th1'][-1] - th0[0] == pytest.approx(0.05, rel=1e-6)
    assert s['v_P'][-1] > 0


def test_non_finite_command_is_recorded_as_the_zero_the_plant_applies():
    core = SimCore(Scenario(duration_s=0.1))
    while not core.done:
        core.sample()
        core.apply(Command(theta_dot=(math.nan, 0.0, 0.0), tau=(math.inf, 0.0)))
    s = core.series()
    assert np.all(s['th1_dot'] == 0.0) and np.all(s['tau_rw'] == 0.0)
    assert core.input_faults == core.n_steps and 'not finite' in core.last_input_fault
    assert np.all(np.isfinite(s['X_P']))


def test_late_controller_signals_are_merged_by_stamp():
    core = SimCore(Scenario(duration_s=0.1, control_rate_hz=50.0))    # 6 rows
    for k in range(6):
        s = core.sample()
        safe = k == 3
        core.apply(Command(base_safe_stop=safe))
        if k in (0, 1, 4, 5):
            core.add_platform_error(s.t_ns, 0.1 * k, 0.0, 0.0, 1.0 + k, 2.0, 1.0)
            core.add_platform_motion(s.t_ns, 0.007, 0.001)
        assert core.missing_late() == (k == 2)
    series = core.series()
    assert list(series['s1'][[0, 1, 4, 5]]) == [1.0, 2.0, 5.0, 6.0]
    assert math.isnan(series['s1'][2]) and math.isnan(series['v_P_est'][2])   # never arrived: NaN
    assert series['s1'][3] == 0.0                         # safe stop: no surfaces, as closed_loop records
    assert list(series['v_P_est'][[0, 1, 4, 5]]) == [0.007] * 4


def test_command_from_messages_and_series_file(tmp_path):
    arm = SimpleNamespace(velocity=[0.1, -0.2, 0.3], saturated=True, near_singular=False, safe_stop=False)
    base = SimpleNamespace(right_torque=0.5, left_torque=-0.5, saturated=False, safe_stop=True)
    c = command_from_messages(arm, base)
    assert c.theta_dot == (0.1, -0.2, 0.3) and c.tau == (0.5, -0.5)
    assert c.arm_saturated and c.base_safe_stop and not c.arm_safe_stop
    core = SimCore(Scenario(duration_s=0.1))
    while not core.done:
        core.sample()
        core.apply(c)
    path = tmp_path / 's.npz'
    save_series(path, core.series())
    back = load_series(path)
    assert set(back) == set(SIGNALS) and back['safe_stop'].dtype == bool and back['safe_stop'].all()
    np.savez(tmp_path / 'bad.npz', t=np.zeros(2))
    with pytest.raises(ValueError, match='lacks signals'):
        load_series(tmp_path / 'bad.npz')
