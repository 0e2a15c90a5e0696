"""The sim package's executables bound their DDS teardown (wmm_control.exit_deadline) with the exit
status they decided, once nothing is left to save: the recorder after its bag is closed, the player
after it has played and printed, the Foxglove view after its server is closed, replay_check around its
probe's teardown. Each main runs in a child that owns its process, with the deadline replaced by a
line 'armed <status>'."""
from pathlib import Path

from wmm_test_support.process_checks import run_with_deadline_seen

SAMPLE_BAG = Path(__file__).resolve().parents[2] / 'bags' / 'sample'


def test_the_recorder_arms_its_deadline_with_status_2_on_a_bad_parameter(tmp_path):
    code, err, out = run_with_deadline_seen('wmm_sim.nodes.recorder', 'recorder', '--ros-args', '-p',
                                            f'output:={tmp_path / "bag"}', '-p', 'flush_period_s:=0.001')
    assert code == 2 and err.count('armed 2') == 1, out
    assert 'flush_period_s' in out, out


def test_the_player_arms_its_deadline_with_status_0_after_it_played(tmp_path):
    code, err, out = run_with_deadline_seen('wmm_sim.nodes.player', 'player', str(SAMPLE_BAG),
                                            '--duration', '0.2', '--rate', '10')
    assert code == 0 and err.count('armed 0') == 1, out
    assert 'player: published' in out, out


def test_the_foxglove_view_arms_its_deadline_with_status_2_on_a_bad_parameter():
    code, err, out = run_with_deadline_seen('wmm_sim.nodes.foxglove_view', 'foxglove_view', '--ros-args',
                                            '-p', 'port:=-5')
    assert code == 2 and err.count('armed 2') == 1, out


def test_replay_check_bounds_its_probe_teardown_then_compares_and_passes():
    # armed with 2 (nothing compared yet) around the probe's teardown, cancelled before the comparison
    code, err, out = run_with_deadline_seen('wmm_sim.replay_check', str(SAMPLE_BAG), '--max-steps', '20')
    assert code == 0 and err.count('armed 2') == 1, out
    assert 'replay_check: PASS' in out, out
