"""Player: selection/timing plan on a synthetic bag, playback into the graph, bad input."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from wmm_control import topics as T
from wmm_sim.process_graph import executable_path
from wmm_test_support.graph_probe import wait_exit, wait_until

sys.path.insert(0, str(Path(__file__).parent))
import bag_synth  # noqa: E402

from wmm_sim.bag import BagError, BagReader, BagWriter, default_qos_dict  # noqa: E402
from wmm_sim.nodes.player import parse_remaps, plan  # noqa: E402

N = 40
SENSORS = [T.TRACKING_ERROR, T.JOINT_STATES, T.WHEEL_ENCODERS]


@pytest.fixture
def synth_bag(tmp_path):
    return bag_synth.write_synthetic_bag(tmp_path / 'synth', N, SENSORS)


def run_player(*args, timeout=60):
    exe = str(executable_path('wmm_sim', 'player'))
    return subprocess.run([exe, *map(str, args)], capture_output=True, text=True, timeout=timeout)


# ---------------------------------------------------------------- plan (ROS-free)
def test_plan_all_topics_in_time_order(synth_bag):
    p = plan(BagReader(synth_bag))
    assert p.clock_from_bag and p.counts == {t: N for t in SENSORS + [T.CLOCK]}
    times = [t for t, _, _ in p.items]
    assert times == sorted(times) and p.damage is None
    # /clock of step k precedes the sensors of step k (recorded order)
    assert [topic for _, topic, _ in p.items[:4]] == [T.CLOCK] + SENSORS


def test_plan_start_duration_topics_remap(synth_bag):
    reader = BagReader(synth_bag)
    p = plan(reader, [T.TRACKING_ERROR], start_s=0.1, duration_s=0.095,
             remaps=parse_remaps(['/wmm/tracking_error:=/x']))
    # bag starts at step 0 (t=10 ms); 0.1 s in = step 10; 95 ms = steps 10..19 -> 10 messages each
    assert p.counts == {'/x': 10, T.CLOCK: 10}
    dec = reader.decoder(T.TRACKING_ERROR)
    ks = [bag_synth.index_of(T.TRACKING_ERROR, dec(d)) for _, t, d in p.items if t == '/x']
    assert ks == list(range(10, 20))
    assert plan(reader, [T.TRACKING_ERROR], clock='off').counts == {T.TRACKING_ERROR: N}


class _StreamReader:
    """Stands in for BagReader.messages: yields (topic, log time) in the given order, counting reads."""

    def __init__(self, times):
        self.times, self.read = times, 0

    def messages(self, topics, start_ns=None, end_ns=None):
        from wmm_sim.bag import BagMessage
        for t in self.times:
            self.read += 1
            yield BagMessage('/a', t, t, b'%d' % t)


def _stream_plan(reader):
    from wmm_sim.nodes.player import PlayPlan
    return PlayPlan(reader, ['/a'], {}, {'/a': 'x/msg/Y'}, {}, 0, None, False)


def test_plan_streams_in_bounded_memory_and_sorts_receive_order_jitter():
    ms = 1_000_000
    times = [k * ms for k in range(100_000)]             # 100 s at 1 kHz
    times[500], times[501] = times[501], times[500]      # receive-order jitter inside the window
    reader = _StreamReader(times)
    out = []
    for t, topic, data in _stream_plan(reader).iter_items():
        out.append(t)
        assert reader.read - len(out) <= 1001            # never more than the 1 s window in memory
    assert out == sorted(times)


def test_plan_keeps_a_message_older_than_the_window_instead_of_dropping_it():
    ms = 1_000_000
    times = [k * ms for k in range(3000)] + [5 * ms]     # 3 s late: beyond the 1 s window
    out = [t for t, _, _ in _stream_plan(_StreamReader(times)).iter_items()]
    assert sorted(out) == sorted(times) and out.index(5 * ms, 6) > 1000   # played late, not lost


MOTOR_COMMANDS = [T.ARM_JOINT_VELOCITY_CMD, T.BASE_WHEEL_TORQUE_CMD]


def test_plan_never_plays_the_motor_command_topics_without_the_explicit_option(tmp_path):
    """issue 14: playing a bag that holds the command topics (bags/sample does) on the robot PC drove the
    motors. By default the player leaves them out; naming one, or remapping a topic onto one, needs
    --play-commands."""
    bag = bag_synth.write_synthetic_bag(tmp_path / 'cmds', 5, SENSORS + MOTOR_COMMANDS)
    reader = BagReader(bag)
    p = plan(reader)
    assert not set(MOTOR_COMMANDS) & set(p.counts) and set(SENSORS) <= set(p.counts)
    for topics, remaps in (([T.ARM_JOINT_VELOCITY_CMD], None),
                           ([T.TRACKING_ERROR], {T.TRACKING_ERROR: T.BASE_WHEEL_TORQUE_CMD})):
        with pytest.raises(BagError, match='--play-commands'):
            plan(reader, topics, remaps=remaps)
    assert set(MOTOR_COMMANDS) <= set(plan(reader, play_commands=True).counts)
    assert plan(reader, [T.BASE_WHEEL_TORQUE_CMD], play_commands=True).counts[T.BASE_WHEEL_TORQUE_CMD] == 5


def test_player_names_the_option_when_asked_for_a_command_topic():
    bag = Path(__file__).resolve().parents[2] / 'bags' / 'sample'
    _one_error_line(run_player(bag, '--topics', T.ARM_JOINT_VELOCITY_CMD), '--play-commands')


def test_plan_rejects_missing_topic_and_bad_arguments(synth_bag):
    reader = BagReader(synth_bag)
    with pytest.raises(BagError, match='/wmm/odom'):
        plan(reader, [T.ODOM])
    with pytest.raises(BagError):
        plan(reader, start_s=-1)
    with pytest.raises(BagError, match='from:=/to'):
        parse_remaps(['/a=/b'])


# ---------------------------------------------------------------- into the graph
@pytest.mark.graph
def test_player_publishes_selection_with_clock(ros_graph, ros_node, synth_bag):
    from rosgraph_msgs.msg import Clock
    from wmm_msgs.msg import TrackingError
    got = ros_node.collect('/replayed', TrackingError, qos=1000)
    clocks = ros_node.collect(T.CLOCK, Clock, qos=1000)
    proc = ros_graph.start_command(
        [str(executable_path('wmm_sim', 'player')), str(synth_bag), '--rate', '5', '--start', '0.1',
         '--duration', '0.195', '--topics', T.TRACKING_ERROR, '--remap', f'{T.TRACKING_ERROR}:=/replayed',
         '--wait-subscribers', '1'], 'player')
    ros_node.wait_for_messages('/replayed', 20, graph=ros_graph)
    wait_exit(proc, 30, ros_node.spin, 'player to finish')
    ros_node.spin_for(0.2)
    assert proc.popen.returncode == 0, proc.log()
    ks = [bag_synth.index_of(T.TRACKING_ERROR, m) for m in got]
    assert ks == list(range(10, 30))  # steps 10..29, in order, none lost
    ck = [bag_synth.index_of(T.CLOCK, c) for c in clocks]
    assert ck == list(range(10, 30))  # the bag's own /clock, same steps
    assert 'published 40 message(s)' in proc.log()


@pytest.mark.graph
def test_player_generates_clock_for_bag_without_one(ros_graph, ros_node, tmp_path):
    from rosgraph_msgs.msg import Clock
    from wmm_msgs.msg import TrackingError
    bag = bag_synth.write_synthetic_bag(tmp_path / 'noclock', 20, [T.TRACKING_ERROR], with_clock=False)
    got = ros_node.collect(T.TRACKING_ERROR, TrackingError, qos=1000)
    clocks = ros_node.collect(T.CLOCK, Clock, qos=1000)
    proc = ros_graph.start_command([str(executable_path('wmm_sim', 'player')), str(bag), '--rate', '2',
                                    '--wait-subscribers', '1'], 'player')
    ros_node.wait_for_messages(T.TRACKING_ERROR, 20, graph=ros_graph)
    wait_exit(proc, 30, ros_node.spin, 'player to finish')
    ros_node.spin_for(0.2)
    assert proc.popen.returncode == 0, proc.log()
    ns = [c.clock.sec * 10**9 + c.clock.nanosec for c in clocks]
    assert ns == sorted(ns) and len(ns) >= 20
    reader = BagReader(bag)
    assert ns[-1] == reader.end_ns and ns[0] >= reader.start_ns  # bag (log) time, never ahead
    assert len(got) == 20


# ---------------------------------------------------------------- bad input
def _one_error_line(res, *words):
    assert res.returncode != 0
    assert 'Traceback' not in res.stderr + res.stdout
    errors = [ln for ln in res.stderr.splitlines() if 'error' in ln]
    assert len(errors) == 1, res.stderr
    for w in words:
        assert w in errors[0], errors[0]


def test_player_missing_bag(tmp_path):
    _one_error_line(run_player(tmp_path / 'nope'), 'does not exist')


def test_player_corrupt_bag(tmp_path):
    d = tmp_path / 'garbage'
    d.mkdir()
    (d / 'garbage_0.mcap').write_bytes(b'not an mcap file at all' * 20)
    _one_error_line(run_player(d), 'not a readable MCAP')


def test_player_missing_topic(synth_bag):
    _one_error_line(run_player(synth_bag, '--topics', T.ODOM), T.ODOM)


def test_player_unknown_type(tmp_path):
    bag = tmp_path / 'unknown'
    with BagWriter(bag) as w:
        w.add_topic('/mystery', 'nopkg_msgs/msg/Mystery', [default_qos_dict()],
                    type_description_hash='RIHS01_' + '0' * 64, definition='int32 x\n')
        w.write('/mystery', 1, b'\x00\x01\x00\x00\x05\x00\x00\x00')
    _one_error_line(run_player(bag, '--topics', '/mystery'), 'nopkg_msgs/msg/Mystery', '--topics')
    _one_error_line(run_player(bag), 'nothing to play by default', '/mystery', '--topics')  # not in the contract


def test_player_truncated_bag_plays_healthy_part(tmp_path, synth_bag):
    bag = tmp_path / 'cut'
    shutil.copytree(synth_bag, bag)
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) * 2 // 3])
    healthy = BagReader(bag)
    assert healthy.damage and 0 < healthy.message_count < N * 4
    res = run_player(bag, '--rate', '20')
    assert res.returncode == 3
    _one_error_line(res, 'damaged')
    assert f'published {healthy.message_count} message(s)' in res.stdout


@pytest.mark.graph
def test_player_loop_repeats_the_selection(ros_graph, ros_node, tmp_path):
    from wmm_msgs.msg import TrackingError
    bag = bag_synth.write_synthetic_bag(tmp_path / 'loop', 10, [T.TRACKING_ERROR], with_clock=False)
    got = ros_node.collect(T.TRACKING_ERROR, TrackingError, qos=1000)
    proc = ros_graph.start_command([str(executable_path('wmm_sim', 'player')), str(bag), '--rate', '4',
                                    '--loop', '--loops', '3', '--clock', 'off', '--wait-subscribers', '1'],
                                   'player')
    ros_node.wait_for_messages(T.TRACKING_ERROR, 30, graph=ros_graph)
    wait_exit(proc, 30, ros_node.spin, 'player to finish')
    assert proc.popen.returncode == 0, proc.log()
    assert [bag_synth.index_of(T.TRACKING_ERROR, m) for m in got] == list(range(10)) * 3


@pytest.mark.graph
def test_player_interrupted_stops_cleanly(ros_graph, ros_node, synth_bag):
    import signal
    from wmm_msgs.msg import TrackingError
    got = ros_node.collect(T.TRACKING_ERROR, TrackingError, qos=1000)
    proc = ros_graph.start_command([str(executable_path('wmm_sim', 'player')), str(synth_bag), '--rate', '0.05',
                                    '--topics', T.TRACKING_ERROR, '--clock', 'off', '--wait-subscribers', '1'],
                                   'player')
    ros_node.wait_for_messages(T.TRACKING_ERROR, 1, graph=ros_graph)  # playing (40 msgs take ~8 s)
    proc.signal(signal.SIGINT)
    wait_exit(proc, 20, ros_node.spin, 'player to stop')
    assert proc.popen.returncode == 0 and 'Traceback' not in proc.log(), proc.log()
    assert 'interrupted after' in proc.log() and len(got) < N


def test_recorder_refuses_an_existing_bag_directory(tmp_path):
    out = tmp_path / 'taken'
    out.mkdir()
    (out / 'something').write_text('x')
    res = subprocess.run([str(executable_path('wmm_sim', 'recorder')), '--ros-args', '-p', f'output:={out}'],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and 'Traceback' not in res.stderr + res.stdout
    assert 'already exists' in res.stderr
