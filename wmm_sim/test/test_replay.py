"""Replay regression (make replay): the committed sample bag replays bit-exact into fresh controllers;
a changed controller is caught; bad input is one error line."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import bag_synth  # noqa: E402

from wmm_control import topics as T  # noqa: E402
from wmm_sim.bag import BagError, BagReader  # noqa: E402
from wmm_sim.replay_check import compare, cdr_header_stamp, load_replay_input  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[2] / 'bags' / 'sample'


def replay(*args, timeout=240):
    return subprocess.run([sys.executable, '-m', 'wmm_sim.replay_check', *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def test_cdr_header_stamp_reads_the_serialised_stamp():
    from rclpy.serialization import serialize_message
    msg = bag_synth.make_message(T.TRACKING_ERROR, 1234)
    assert cdr_header_stamp(serialize_message(msg)) == 1235 * bag_synth.STEP_NS


def test_compare_takes_the_largest_deviation_on_common_stamps():
    rec = {'tau_rw': {1: 0.0, 2: 1.0, 3: 5.0}}
    rep = {'tau_rw': {1: 0.0, 2: 1.5, 4: 9.0}}
    (d,) = compare(rec, rep, 0, {'default': 0.1})
    assert (d.max_abs, d.at_s, d.compared, d.ok) == (0.5, 2e-9, 2, False)


def test_sample_bag_has_what_the_replay_needs():
    reader = BagReader(SAMPLE)
    assert reader.damage is None
    inp = load_replay_input(reader)
    assert inp.parameter_source.startswith('recorded parameters')
    assert inp.parameters[T.MANIPULATOR_CONTROLLER]['profile'] in ('paper', 'production')
    assert len(inp.steps) >= 200 and all(len(inp.recorded[s]) == len(inp.steps) for s in inp.recorded)


@pytest.mark.graph
def test_replay_of_the_sample_bag_passes():
    res = replay(SAMPLE)
    assert res.returncode == 0, res.stdout + res.stderr
    assert 'replay_check: PASS' in res.stdout
    for sig in ('th1_dot', 'tau_rw', 'v_P'):
        assert any(line.startswith(sig) and line.rstrip().endswith('ok') for line in res.stdout.splitlines())


@pytest.mark.graph
def test_replay_catches_a_changed_controller():
    reader = BagReader(SAMPLE)
    recorded = load_replay_input(reader).parameters[T.MANIPULATOR_CONTROLLER]['profile']
    other = 'paper' if recorded == 'production' else 'production'
    res = replay(SAMPLE, '--profile', other, '--max-steps', 60)
    assert res.returncode == 1, res.stdout + res.stderr
    assert 'FAIL' in res.stdout and 'th1_dot' in res.stdout.split('FAIL:')[-1]


def test_replay_bag_without_controller_inputs_is_one_error_line(tmp_path):
    bag = bag_synth.write_synthetic_bag(tmp_path / 'thin', 10, [T.TRACKING_ERROR])
    with pytest.raises(BagError, match=T.WHEEL_ENCODERS):
        load_replay_input(BagReader(bag))
    res = replay(bag)
    assert res.returncode == 2 and 'Traceback' not in res.stderr
    assert res.stderr.strip().count('\n') == 0 and T.WHEEL_ENCODERS in res.stderr


def test_replay_without_recorded_parameters_uses_the_profile_and_the_bag_rate(tmp_path):
    topics = [T.TRACKING_ERROR, T.JOINT_STATES, T.WHEEL_ENCODERS, T.ARM_JOINT_VELOCITY_CMD]
    bag = bag_synth.write_synthetic_bag(tmp_path / 'plain', 12, topics, custom_data={'wmm.profile': 'paper'})
    inp = load_replay_input(BagReader(bag))
    assert inp.parameters[T.MANIPULATOR_CONTROLLER] == {'profile': 'paper', 'control_rate_hz': 100.0}
    assert "profile 'paper' at 100 Hz" in inp.parameter_source
    assert len(inp.steps) == 12 and set(inp.recorded) == {'th1_dot', 'th2_dot', 'th3_dot', 'arm_safe_stop'}
    assert inp.recorded['th1_dot'][inp.steps[3]] == 3.0  # make_message: velocity[0] = k
    assert load_replay_input(BagReader(bag), profile='production').parameters[T.PLATFORM_CONTROLLER]['profile'] \
        == 'production'


@pytest.mark.parametrize('shutting_down', [True, False], ids=['signal_shutdown', 'real_error'])
def test_a_runtime_error_of_the_signal_shutdown_is_an_interrupt_not_a_crash(monkeypatch, capsys, shutting_down):
    """rclpy's SIGINT handler shuts the context down under a take: rclpy 7.1.6 raises a pybind11
    RuntimeError there (a fresh-clone make test: replay_check exited 1 with that traceback on SIGINT).
    That is the interrupt: exit 0 and say so. The same error with rclpy still up is a real one: raised."""
    import rclpy
    from wmm_sim import dds_isolation, replay_check

    def interrupted_replay(*args, **kwargs):
        raise RuntimeError("Unable to convert call argument '0' to Python object")
    monkeypatch.setattr(replay_check, 'run_replay', interrupted_replay)
    monkeypatch.setattr(dds_isolation, 'apply_local_dds_env', lambda: 7)
    monkeypatch.setattr(rclpy, 'ok', lambda *a, **k: not shutting_down)
    if shutting_down:
        assert replay_check.main([str(SAMPLE)]) == 0
        assert 'interrupted after step 0' in capsys.readouterr().out
    else:
        with pytest.raises(RuntimeError, match='Unable to convert'):
            replay_check.main([str(SAMPLE)])
