"""Controller node parameters (run-time SetParameters, params files, bad start values), timer mode,
executors, clean shutdown and the launch file. Process level: installed executables."""
import math
import signal
from pathlib import Path

import pytest

from wmm_control import params, topics
from wmm_control.manipulator_controller import ManipulatorController
from wmm_test_support.lockstep_probe import NS, LockstepProbe, SensorSet
from wmm_test_support.process_checks import one_error_line
from wmm_control.nodes.specs import config_path, controller_specs

pytestmark = pytest.mark.graph

MANIP, PLAT = topics.MANIPULATOR_CONTROLLER, topics.PLATFORM_CONTROLLER
ARM, TAU, MOTION = topics.ARM_JOINT_VELOCITY_CMD, topics.BASE_WHEEL_TORQUE_CMD, topics.PLATFORM_MOTION
PKG_DIR = Path(__file__).resolve().parents[1]
ERROR = b'\x02'


def _call(probe, srv_type, name, request, timeout=15.0):
    from wmm_test_support.graph_probe import call_idempotent
    client = probe.node.create_client(srv_type, name)
    try:       # parameter services only: idempotent, so a response lost to discovery is asked again
        return call_idempotent(client, request, timeout, lambda dt: probe.spin_once(dt), name)
    finally:
        probe.node.destroy_client(client)


def set_params(probe, node_name, values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    return _call(probe, SetParameters, f'/{node_name}/set_parameters', req).results


def get_params(probe, node_name, names):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    res = _call(probe, GetParameters, f'/{node_name}/get_parameters', GetParameters.Request(names=list(names)))
    return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}


@pytest.fixture
def probe(ros_node):
    return LockstepProbe(ros_node.node)


def _first_step(probe, graph, t, s):
    """One stamp below the previous: a fresh first step (no feedback needed, v_P = w_P = 0)."""
    return probe.step(t, s, (ARM,), timeout=15.0, report=graph.report)[ARM]


def test_set_parameters_refuses_bad_values_with_a_reason_and_applies_good_ones(ros_graph, probe):
    ros_graph.start('wmm_control', MANIP, name=MANIP, params={'trigger': 'synced', 'control_rate_hz': 100.0})
    probe.wait_connected(report=ros_graph.report, platform=False)
    s = SensorSet(e=(0.004, 0.006, -0.1))
    base = params.load_profile('production')

    def expected(profile):
        return ManipulatorController(profile).step(s.e, s.theta, 0.0, 0.0, 0.01).theta_dot

    out = _first_step(probe, ros_graph, 1000 * NS, s)
    assert list(out.velocity) == pytest.approx(expected(base), abs=1e-12)

    refused = {
        'negative gain': {'manipulator.k1': -1.0},
        'rate 0': {'control_rate_hz': 0.0},
        'wrong type': {'manipulator.k1': 'fast'},
        'integer for a double': {'manipulator.k2': 2},
        'bad trigger': {'trigger': 'sometimes'},
        'read-only profile': {'profile': 'paper'},
        'v_R above range': {'v_R': 5.0},
    }
    for what, change in refused.items():
        (res,) = set_params(probe, MANIP, change)
        assert not res.successful, what
        assert res.reason.strip(), f'{what}: refused without a reason'
    (res,) = set_params(probe, MANIP, {'manipulator.k1': -1.0})
    assert 'manipulator.k1' in res.reason
    ros_graph.assert_alive()
    values = get_params(probe, MANIP, ['manipulator.k1', 'manipulator.k2', 'control_rate_hz', 'trigger'])
    assert values == {'manipulator.k1': base.manipulator.k1, 'manipulator.k2': base.manipulator.k2,
                      'control_rate_hz': 100.0, 'trigger': 'synced'}
    # still running with the old values
    out = _first_step(probe, ros_graph, 900 * NS, s)
    assert list(out.velocity) == pytest.approx(expected(base), abs=1e-12)

    results = set_params(probe, MANIP, {'manipulator.k1': 3.0, 'manipulator.k3': 0.25})
    assert all(r.successful for r in results), [r.reason for r in results]
    assert get_params(probe, MANIP, ['manipulator.k1'])['manipulator.k1'] == 3.0
    changed = params.profile_from_parameters({'manipulator.k1': 3.0, 'manipulator.k3': 0.25}, base)
    out = _first_step(probe, ros_graph, 800 * NS, s)
    assert list(out.velocity) == pytest.approx(expected(changed), abs=1e-12)
    assert max(abs(a - b) for a, b in zip(expected(changed), expected(base))) > 1e-6   # the change shows

    # switching the trigger at run time: the timer now publishes by itself (inputs stale -> safe stop)
    results = set_params(probe, MANIP, {'trigger': 'timer', 'input_timeout_s': 0.2})
    assert all(r.successful for r in results), [r.reason for r in results]
    n = len(probe.by_stamp[ARM])
    probe.spin_until(lambda: len(probe.by_stamp[ARM]) >= n + 3, 20.0, 'timer-mode commands', ros_graph.report)
    newest = probe.by_stamp[ARM][max(probe.by_stamp[ARM])]
    assert newest.safe_stop and list(newest.velocity) == [0.0, 0.0, 0.0]


def test_parameters_are_declared_typed_ranged_and_described(ros_graph, probe):
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import DescribeParameters
    ros_graph.start('wmm_control', PLAT, name=PLAT)
    names = list(params.PARAMETER_SPECS) + ['control_rate_hz', 'input_timeout_s', 'trigger', 'profile',
                                            'executor']
    res = _call(probe, DescribeParameters, f'/{PLAT}/describe_parameters', DescribeParameters.Request(names=names))
    by_name = {d.name: d for d in res.descriptors}
    assert set(by_name) == set(names)
    for name, spec in params.PARAMETER_SPECS.items():
        d = by_name[name]
        assert d.type == ParameterType.PARAMETER_DOUBLE, name
        assert spec.description in d.description and spec.unit in d.description, name
        (rng,) = d.floating_point_range
        assert (rng.from_value, rng.to_value) == (spec.min, spec.max), name
    (rng,) = by_name['control_rate_hz'].floating_point_range
    assert (rng.from_value, rng.to_value) == (50.0, 1000.0)
    assert by_name['profile'].read_only and by_name['trigger'].type == ParameterType.PARAMETER_STRING


def test_both_profiles_load_from_their_yaml_files(ros_graph, probe):
    assert config_path('paper').is_file() and config_path('production').is_file()
    ros_graph.start('wmm_control', MANIP, name=MANIP, params_files=[str(config_path('paper'))])
    ros_graph.start('wmm_control', PLAT, name=PLAT, params_files=[str(config_path('production'))])
    for node_name, profile in ((MANIP, 'paper'), (PLAT, 'production')):
        flat = params.profile_to_parameters(params.load_profile(profile))
        got = get_params(probe, node_name, ['profile', *flat])
        assert got.pop('profile') == profile
        assert got == flat, node_name
    # the two profiles differ, so the check above distinguishes them
    assert params.profile_to_parameters(params.PAPER) != params.profile_to_parameters(params.PRODUCTION)


BAD_START = [
    (MANIP, {'manipulator.k1': -1.0}, 'manipulator.k1'),
    (PLAT, {'platform.k6': 'abc'}, 'platform.k6'),
    (MANIP, {'profile': 'lab'}, 'profile'),
    (PLAT, {'control_rate_hz': 0.0}, 'control_rate_hz'),
    (MANIP, {'trigger': 'never'}, 'trigger'),
    (PLAT, {'executor': 'threads'}, 'executor'),
]


def test_bad_parameter_at_start_exits_non_zero_with_one_clear_line(ros_graph):
    procs = [(ros_graph.start('wmm_control', exe, name=exe, params=args), exe, needle)
             for exe, args, needle in BAD_START]      # all at once: start-up is the slow part
    for proc, exe, needle in procs:
        one_error_line(proc, exe, needle)


def test_sigterm_and_sigint_shut_down_cleanly(ros_graph, ros_node):
    procs = {sig: ros_graph.start('wmm_control', MANIP, name=f'{MANIP}_{sig.name.lower()}',
                                  extra_args=['--executor', ex])
             for sig, ex in ((signal.SIGTERM, 'events'), (signal.SIGINT, 'single'))}
    ros_node.wait_for_nodes([f'{MANIP}_sigterm', f'{MANIP}_sigint'], graph=ros_graph)
    for sig, proc in procs.items():
        proc.signal(sig)
        assert proc.wait(20) == 0, proc.log()
        assert 'Traceback' not in proc.log(), proc.log()


@pytest.mark.parametrize('executor', ['events', 'single'])
def test_timer_mode_stops_without_inputs_and_runs_with_fresh_ones(ros_graph, probe, executor):
    common = {'trigger': 'timer', 'control_rate_hz': 50.0, 'input_timeout_s': 0.25, 'executor': executor}
    ros_graph.start('wmm_control', MANIP, name=MANIP, params=common)
    ros_graph.start('wmm_control', PLAT, name=PLAT, params=common)
    probe.wait_connected(report=ros_graph.report)
    arm = probe.by_stamp[ARM]
    tau = probe.by_stamp[TAU]
    # no sensor input at all: zero commands with safe_stop, ERROR naming the missing input
    probe.spin_until(lambda: len(arm) >= 3 and len(tau) >= 3, 20.0, 'timer-mode commands', ros_graph.report)
    assert all(m.safe_stop and list(m.velocity) == [0.0, 0.0, 0.0] for m in arm.values())
    assert all(m.safe_stop and m.right_torque == 0.0 for m in tau.values())
    st = probe.wait_status(MANIP, lambda st: st.level == ERROR and 'no message' in st.message,
                           report=ros_graph.report)
    assert topics.TRACKING_ERROR in st.message or topics.JOINT_STATES in st.message
    # fresh inputs stamped with the clock: real commands
    clock = probe.node.get_clock()
    s = SensorSet(e=(0.004, 0.006, -0.1))
    k = [0]

    def feed_until(pred, what):
        def ok():
            k[0] += 1
            probe.publish(clock.now().nanoseconds, SensorSet(e=s.e, ticks=(k[0], k[0])))
            return pred()
        probe.spin_until(ok, 30.0, what, ros_graph.report)

    def newest(d):
        return d[max(d)]
    feed_until(lambda: arm and tau and not newest(arm).safe_stop and not newest(tau).safe_stop,
               'commands without safe_stop')
    assert any(v != 0.0 for v in newest(arm).velocity)
    # inputs stop: stale -> safe stop again (by itself, from the timer)
    n_arm = len(arm)
    probe.spin_until(lambda: len(arm) > n_arm and newest(arm).safe_stop and newest(tau).safe_stop, 20.0,
                     'safe stop after the inputs went stale', ros_graph.report)
    st = probe.latest_status(PLAT)
    assert st is not None
    probe.wait_status(PLAT, lambda st: st.level == ERROR and 'stale' in st.message, report=ros_graph.report)


def test_launch_file_starts_both_controllers_of_their_specs():
    from wmm_test_support.launch_files import assert_launch_file_starts, load_launch_file
    path = PKG_DIR / 'launch' / 'controllers.launch.py'
    mod = load_launch_file(path)        # no launch import at module level: this works without launch
    assert {a[0] for a in mod.ARGUMENTS} >= {'profile', 'trigger', 'use_sim_time'}
    cases = (({}, controller_specs('production', control_rate_hz=100.0)),
             ({'profile': 'paper', 'trigger': 'synced', 'use_sim_time': 'true', 'control_rate_hz': '200'},
              controller_specs('paper', trigger='synced', use_sim_time=True, control_rate_hz=200.0)))
    assert all(len(expected) == 2 for _, expected in cases)
    assert_launch_file_starts(mod, cases)
    specs = controller_specs('paper', trigger='synced', use_sim_time=True, control_rate_hz=200.0)
    assert [s.executable for s in specs] == [MANIP, PLAT]
    for s in specs:
        assert s.parameters['profile'] == 'paper' and s.parameters['trigger'] == 'synced'
        assert s.parameters['use_sim_time'] is True and s.parameters['control_rate_hz'] == 200.0
        assert s.params_files == (str(config_path('paper')),)
        assert '--params-file' in s.ros_arguments()
    with pytest.raises(ValueError):
        controller_specs(trigger='often')
    assert not math.isnan(params.load_profile('paper').v_R)


def test_timer_mode_runs_on_sim_time(ros_graph, probe):
    """use_sim_time: the timer follows /clock and the commands are stamped with the sim clock."""
    from rosgraph_msgs.msg import Clock
    common = {'trigger': 'timer', 'control_rate_hz': 50.0, 'input_timeout_s': 0.5, 'use_sim_time': True}
    ros_graph.start('wmm_control', MANIP, name=MANIP, params=common)
    ros_graph.start('wmm_control', PLAT, name=PLAT, params=common)
    probe.wait_connected(report=ros_graph.report)
    clock_pub = probe.node.create_publisher(Clock, topics.CLOCK, 10)
    probe.spin_until(lambda: clock_pub.get_subscription_count() >= 2, 20.0, '/clock subscribers',
                     ros_graph.report)
    arm, tau = probe.by_stamp[ARM], probe.by_stamp[TAU]
    sim_t = [500 * NS]
    k = [0]

    def advance():
        k[0] += 1
        sim_t[0] += 5_000_000                     # 5 ms of sim time per poll
        sec, nsec = divmod(sim_t[0], NS)
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = sec, nsec
        clock_pub.publish(msg)
        probe.publish(sim_t[0], SensorSet(e=(0.004, 0.006, -0.1), ticks=(k[0], k[0])))
        good = [t for t, m in arm.items() if not m.safe_stop]
        return bool(good) and any(not m.safe_stop for m in tau.values())
    probe.spin_until(advance, 30.0, 'commands on sim time', ros_graph.report)
    stamps = [t for t, m in arm.items() if not m.safe_stop]
    assert all(500 * NS < t <= sim_t[0] for t in stamps)   # sim clock, not wall clock (~1.8e9 s)
