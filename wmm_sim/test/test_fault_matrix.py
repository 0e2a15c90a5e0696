"""Fault matrix, controller side: each fault against both controller processes in lockstep + a recorder.

One rig (fault_helpers.Rig) serves the module: the two controllers (trigger: synced, 100 Hz stamps,
input_timeout_s = 50 ms), a recorder process and a LockstepProbe that plays the sim. Every row injects
its fault, then checks the invariants of the matrix (fault_helpers docstring): zero motors within 50 ms
of stamps, /diagnostics naming the fault, recovery, survivors alive without traceback, bags readable.
Each row starts a new run (stamps below every earlier one: both nodes restart), so rows are independent.
The summary table (fault | checked | result) is printed by the pytest plugin at the end of the session.
"""
from __future__ import annotations

import math
import signal
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import fault_helpers as F  # noqa: E402
from fault_helpers import ARM, ERROR, MANIP, MOTION, NS, PLAT, TAU, WARN  # noqa: E402

from wmm_control import topics  # noqa: E402
from wmm_test_support.lockstep_probe import SensorSet  # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]
ZERO_50 = 'zero within 50 ms (stamps)'
INV = 'survivors alive, no traceback, bags readable'


@pytest.fixture(scope='module')
def rig(rclpy_session, tmp_path_factory):
    r = F.Rig(rclpy_session, tmp_path_factory.mktemp('fault_matrix'))
    try:
        yield r
    finally:
        r.close()


def _recovers(rig, runs, nodes=(MANIP, PLAT), since=None, reset=True):
    """Good input again: the fault stays latched (issue 14, finding 2: zero commands with safe_stop at
    the first good stamp); after the explicit reset (each controller's ~/estop_reset, as the operator's
    `ros2 run wmm_control estop_reset`) live commands from both controllers, diagnostics leave ERROR."""
    if reset:
        first = rig.step(*runs[0])
        assert first[ARM].safe_stop or first[TAU].safe_stop, 'resumed by itself without a reset'
        assert F.is_zero(first[TAU]), first[TAU]
        rig.reset_latch()
        runs = runs[1:]
    since = rig.mark() if since is None else since
    out = rig.run_good(runs)
    assert F.is_live(out[ARM]) and F.is_live(out[TAU]), (out[ARM], out[TAU])
    for n in nodes:
        rig.status(n, lambda st: st.level != ERROR, since)
    return out


# --------------------------------------------------------------------------------------- sensor stops
@pytest.mark.fault_matrix(fault='sensor topic stops (/wmm/joint_states)',
                          checked=f'{ZERO_50} after input_timeout_s; ERROR names topic; latched until reset, '
                                  f'then recovers; {INV}')
def test_sensor_topic_stops(rig):
    runs = F.trajectory(24, F.new_run_start())
    rig.run_good(runs[:4])
    t_last_good = runs[3][0]
    since = rig.mark()
    for t, s in runs[4:14]:                      # joint states silent for 100 ms of stamps
        rig.probe.publish(t, s, skip=(topics.JOINT_STATES,))
    t_end = runs[12][0]                           # the last stamp a later one has already released
    rig.wait(t_end, (ARM, TAU))
    t_detect = t_last_good + int(F.TIMEOUT_S * NS)   # stale from here on by the contract
    for topic in (ARM, TAU):
        F.assert_zero_within_50ms(rig.probe.by_stamp[topic], runs[4][0], t_detect, t_end)
    for node in (MANIP, PLAT):
        rig.fault_named(node, since, topics.JOINT_STATES)
    rig.wait(runs[13][0], (ARM, TAU))             # released by the wall-clock supervisor
    _recovers(rig, runs[14:20])
    rig.check_invariants()


# --------------------------------------------------------------------------------------- NaN / inf
@pytest.mark.parametrize('what', ['nan_tracking_error', 'inf_joint_angle', 'nan_wheel_speed_ticks'])
@pytest.mark.fault_matrix(fault='sensor publishes NaN/inf',
                          checked=f'{ZERO_50} (at the bad stamp); ERROR names topic; latched until reset, '
                                  f'then recovers; {INV}')
def test_sensor_nan_inf(rig, what):
    runs = F.trajectory(12, F.new_run_start())
    rig.run_good(runs[:3])
    t, s = runs[3]
    bad, topic, zeroed = {
        'nan_tracking_error': (SensorSet(e=(math.nan, s.e[1], s.e[2]), theta=s.theta, ticks=s.ticks),
                               topics.TRACKING_ERROR, (ARM, TAU)),
        'inf_joint_angle': (SensorSet(e=s.e, theta=(s.theta[0], math.inf, s.theta[2]), ticks=s.ticks),
                            topics.JOINT_STATES, (ARM, TAU)),
        # encoders feed only the platform controller; a non-finite speed must not pass either
        'nan_wheel_speed_ticks': (SensorSet(e=s.e, theta=s.theta, ticks=s.ticks, wheel_speed=(math.nan, 0.0),
                                            ticks_per_rev=0), topics.WHEEL_ENCODERS, (TAU,)),
    }[what]
    since = rig.mark()
    rig.step(t, bad)
    for o in zeroed:
        F.assert_zero_within_50ms(rig.probe.by_stamp[o], t, t, t)
    for node in ((MANIP, PLAT) if ARM in zeroed else (PLAT,)):
        rig.fault_named(node, since, topic)
    _recovers(rig, runs[4:11])
    rig.check_invariants()


# --------------------------------------------------------------------------------------- touch sensor
@pytest.mark.parametrize('what', ['lost_contact_valid_false', 'e_out_of_range'])
@pytest.mark.fault_matrix(fault='touch sensor out of range (lost contact with the seam)',
                          checked=f'{ZERO_50}; ERROR names /wmm/tracking_error; latched on contact until '
                                  f'reset, then recovers; {INV}')
def test_touch_sensor_out_of_range(rig, what):
    runs = F.trajectory(14, F.new_run_start())
    rig.run_good(runs[:3])
    since = rig.mark()
    for t, s in runs[3:6]:                        # three stamps without contact
        bad = (SensorSet(e=(0.0, 0.0, 0.0), valid=False, theta=s.theta, ticks=s.ticks)
               if what == 'lost_contact_valid_false' else
               SensorSet(e=(0.0, 0.5, 0.0), theta=s.theta, ticks=s.ticks))
        rig.step(t, bad)
    for o in (ARM, TAU):
        F.assert_zero_within_50ms(rig.probe.by_stamp[o], runs[3][0], runs[3][0], runs[5][0])
    st = rig.fault_named(MANIP, since, topics.TRACKING_ERROR)
    assert ('valid = false' in st.message) if what == 'lost_contact_valid_false' else ('out of range' in st.message)
    rig.fault_named(PLAT, since, topics.TRACKING_ERROR)
    _recovers(rig, runs[6:13])
    rig.check_invariants()


# --------------------------------------------------------------------------------------- e-stop
@pytest.mark.fault_matrix(fault='emergency stop (/wmm/estop latched)',
                          checked=f'{ZERO_50} of arrival; latched after release; ERROR; resumes only after '
                                  f'one estop_reset command (each controller\'s ~/estop_reset); {INV}')
def test_estop_latches_until_reset(rig):
    runs = F.trajectory(16, F.new_run_start())
    rig.run_good(runs[:3])
    since = rig.mark()
    rig.probe.estop(True)
    for node in (MANIP, PLAT):                    # both latched (the ERROR goes out on arrival)
        rig.fault_named(node, since, 'e-stop')
    rig.probe.estop(False)                        # releasing the button does not clear the latch
    for t, s in runs[3:8]:
        rig.step(t, s)
    # detectable at the first step after the e-stop arrived: runs[3]
    for o in (ARM, TAU):
        F.assert_zero_within_50ms(rig.probe.by_stamp[o], runs[3][0], runs[3][0], runs[7][0])
    print(rig.reset_estop(), end='')              # one command; both report 'e-stop reset'
    _recovers(rig, runs[8:14], reset=False)    # the e-stop reset above cleared the latch
    rig.check_invariants()


# --------------------------------------------------------------------------------------- issue 14
@pytest.mark.fault_matrix(fault='the arm alone in safe stop (e-stop reset on the platform only; issue 14 #1)',
                          checked='platform zero torques with safe_stop within one period of the arm\'s '
                                  'safe_stop, ERROR names manipulator_controller, for 1 s of stamps (no run-away); '
                                  f'both live after the arm\'s reset; {INV}')
def test_platform_obeys_the_arms_safe_stop(rig):
    runs = F.trajectory(130, F.new_run_start())
    rig.run_good(runs[:3])
    since = rig.mark()
    rig.probe.estop(True)
    for node in (MANIP, PLAT):
        rig.fault_named(node, since, 'e-stop')
    rig.probe.estop(False)
    rig.run_good(runs[3:5])
    since = rig.mark()
    rig.reset_latch(nodes=(PLAT,))                 # the arm stays latched: a fault the arm alone holds
    for t, s in runs[5:105]:
        out = rig.step(t, s)
        assert F.is_zero(out[ARM]) and F.is_zero(out[TAU]), (t, out[ARM], out[TAU])
    rig.fault_named(PLAT, since, 'following', MANIP, 'safe_stop')
    assert rig.reset_latch(nodes=(MANIP,)) == ['e-stop cleared']
    _recovers(rig, runs[105:115], reset=False)
    rig.check_invariants()


@pytest.mark.fault_matrix(fault='encoders stale: platform motion feedback invalid (issue 14 #3)',
                          checked='/wmm/platform/motion valid = false + safe_stop (never a re-stamped '
                                  'estimate); arm zero within one period, ERROR names the motion feedback; '
                                  f'recovers after reset; {INV}')
def test_platform_motion_invalid_stops_the_arm(rig):
    runs = F.trajectory(30, F.new_run_start())
    rig.run_good(runs[:4])
    since = rig.mark()
    for t, s in runs[4:14]:
        rig.probe.publish(t, s, skip=(topics.WHEEL_ENCODERS,))
    rig.wait(runs[12][0], (ARM, TAU, MOTION))
    bad = [t for t, _ in runs[4:13] if not rig.probe.by_stamp[MOTION][t].valid]
    assert bad, 'the motion estimate stayed valid with stale encoders'
    for t in bad:
        m = rig.probe.by_stamp[MOTION][t]
        assert m.safe_stop and not m.valid
        nxt = t + F.DT_NS                          # the arm's answer one period later
        if nxt in rig.probe.by_stamp[ARM]:
            assert F.is_zero(rig.probe.by_stamp[ARM][nxt]), nxt
    # in lockstep the platform answers a stale stamp only once it is given up on, so the arm sees its
    # feedback missing first (own fault: 'stale feedback'), then the invalid/safe_stop motion
    rig.fault_named(MANIP, since, topics.PLATFORM_MOTION)
    rig.wait(runs[13][0], (ARM, TAU))
    _recovers(rig, runs[14:24])
    rig.check_invariants()


@pytest.mark.fault_matrix(fault='a fault clears by itself (touch sensor contact back; issue 14 #2)',
                          checked='stays latched at zero until the reset; the resume starts from rest '
                                  f'(first command 0, no step), live after the ramp; {INV}')
def test_no_resume_by_itself_and_no_kick(rig):
    runs = F.trajectory(80, F.new_run_start())
    rig.run_good(runs[:3])
    t, s = runs[3]
    rig.step(t, SensorSet(e=(0.0, 0.0, 0.0), valid=False, theta=s.theta, ticks=s.ticks))
    for t, s in runs[4:20]:                        # contact back for 160 ms: nothing moves
        out = rig.step(t, s)
        assert F.is_zero(out[ARM]) and F.is_zero(out[TAU]), t
    rig.reset_latch()
    arm = [rig.step(t, s)[ARM] for t, s in runs[20:75]]
    first = next(i for i, m in enumerate(arm) if not m.safe_stop)
    assert list(arm[first].velocity) == [0.0, 0.0, 0.0]
    mags = [max(abs(v) for v in m.velocity) for m in arm[first:]]
    assert max(b - a for a, b in zip(mags, mags[1:])) < 0.25 * max(mags), mags
    assert F.is_live(arm[-1])
    rig.check_invariants()


@pytest.mark.fault_matrix(fault='e-stop reset while still pressed (issue 14 #4)',
                          checked='refused with the reason in the Trigger response; still zero; '
                                  f'accepted after release; {INV}')
def test_reset_refused_while_estop_pressed(rig):
    from std_srvs.srv import Trigger
    runs = F.trajectory(20, F.new_run_start())
    rig.run_good(runs[:3])
    since = rig.mark()
    rig.probe.estop(True)
    for node in (MANIP, PLAT):
        rig.fault_named(node, since, 'e-stop')
    for n in (MANIP, PLAT):
        res = rig.call(Trigger, topics.estop_reset_service(n), Trigger.Request())
        assert not res.success and 'pressed' in res.message, res.message
    out = rig.step(*runs[3])
    assert F.is_zero(out[ARM]) and F.is_zero(out[TAU])
    since = rig.mark()
    rig.probe.estop(False)
    for n in (MANIP, PLAT):                        # the release has arrived (1 Hz status says so)
        rig.status(n, lambda st: any(kv.key == 'estop_pressed' and kv.value == 'False' for kv in st.values),
                   since)
    print(rig.reset_estop(), end='')
    _recovers(rig, runs[4:12], reset=False)
    rig.check_invariants()


@pytest.mark.fault_matrix(fault='wheel encoder counter reset (ticks jump to 0; issue 14 #8)',
                          checked='platform zero at the jump stamp, ERROR names the jump, motion invalid (no '
                                  'run-away estimate), arm zero one period later; latched; after reset the '
                                  f'estimate is sane and both live; {INV}')
def test_encoder_counter_reset(rig):
    runs = F.trajectory(60, F.new_run_start())
    rig.run_good(runs[:5])
    offset = 10_000_000                           # the board's counter restarts: ticks drop by this
    shifted = [(t, SensorSet(e=s.e, theta=s.theta, ticks=(s.ticks[0] - offset, s.ticks[1] - offset)))
               for t, s in runs]
    since = rig.mark()
    t5 = runs[5][0]
    out = rig.step(*shifted[5])
    assert F.is_zero(out[TAU]) and not out[MOTION].valid and out[MOTION].safe_stop
    assert abs(out[MOTION].v) < 0.05
    rig.fault_named(PLAT, since, 'jump')
    out = rig.step(*shifted[6])
    assert F.is_zero(out[ARM]) and F.is_zero(out[TAU]), (t5, out[ARM])
    _recovers(rig, shifted[7:20])
    est = [rig.step(t, s)[MOTION] for t, s in shifted[20:40]]
    assert all(m.valid and abs(m.v) < 0.05 for m in est), [(m.valid, m.v) for m in est]
    rig.check_invariants()


@pytest.mark.fault_matrix(fault='a joint at its soft limit (issue 14 #9)',
                          checked='the arm command toward the limit is cut to what one period allows, '
                                  f'WARN names the joint; limits restored: live again; {INV}')
def test_joint_at_its_soft_limit(rig):
    runs = F.trajectory(20, F.new_run_start())
    out = rig.run_good(runs[:5])
    assert abs(out[ARM].velocity[1]) > 1e-3      # the law moves joint_2 on this trajectory
    t, s = runs[5]
    th2 = s.theta[1]
    names = ('safety.joint_2_min', 'safety.joint_2_max', 'safety.joint_limit_margin')
    old = rig.get_params(MANIP, names)
    m = old['safety.joint_limit_margin']
    # a window of +-1e-6 rad around th2: one 10 ms period allows at most 1e-4 rad/s either way
    res = rig.set_params(MANIP, {'safety.joint_2_min': th2 - m - 1e-6, 'safety.joint_2_max': th2 + m + 1e-6})
    assert all(r.successful for r in res), res
    since = rig.mark()
    out = rig.step(t, s)
    assert abs(out[ARM].velocity[1]) <= 1.01e-4 and not out[ARM].safe_stop, out[ARM]
    rig.fault_named(MANIP, since, 'soft limit', 'joint_2', levels=(WARN,))
    assert all(r.successful for r in rig.set_params(MANIP, {k: old[k] for k in names[:2]}))
    out = rig.run_good(runs[6:12])
    assert F.is_live(out[ARM]) and F.is_live(out[TAU])
    rig.check_invariants()


# --------------------------------------------------------------------------------------- parameters
BAD_RUNTIME = [
    ('negative gain', MANIP, {'manipulator.k1': -1.0}, 'manipulator.k1'),
    ('negative gain', PLAT, {'platform.k6': -2.0}, 'platform.k6'),
    ('rate of 0', MANIP, {'control_rate_hz': 0.0}, 'control_rate_hz'),
    ('wrong type', PLAT, {'input_timeout_s': 'fast'}, 'type'),
    ('wrong type', MANIP, {'control_rate_hz': 100}, 'type'),
]


@pytest.mark.fault_matrix(fault='invalid parameters at run time (SetParameters, as ros2 param set)',
                          checked='refused with a reason; WARN diagnostic names it; old values kept; '
                                  f'commands stay live (no fault to stop for); {INV}')
def test_invalid_parameters_at_run_time(rig):
    runs = F.trajectory(10, F.new_run_start())
    rig.run_good(runs[:3])
    for what, node, values, needle in BAD_RUNTIME:
        before = rig.get_params(node, list(values))
        since = rig.mark()
        res = rig.set_params(node, values)
        assert len(res) == 1 and not res[0].successful, (what, res)
        assert needle in res[0].reason, (what, res[0].reason)
        rig.fault_named(node, since, 'parameter change refused', needle, levels=(WARN,))
        assert rig.get_params(node, list(values)) == before, what
    out = rig.run_good(runs[3:8])
    assert F.is_live(out[ARM]) and F.is_live(out[TAU])
    rig.check_invariants()


# --------------------------------------------------------------------------------------- singularity
@pytest.mark.fault_matrix(fault='arm driven toward a singularity (th2 -> 0, stretched arm)',
                          checked='near_singular flagged, WARN names it; rates finite and <= max_joint_rate '
                                  f'(damped, not zeroed: no fault); back to OK at the good posture; {INV}')
def test_singularity(rig):
    runs = F.trajectory(30, F.new_run_start())
    rig.run_good(runs[:3])
    since = rig.mark()
    lim = F.CTRL_LIMITS.max_joint_rate
    outs = []
    for k, (t, s) in enumerate(runs[3:15]):       # th2 from 0.3 rad down to exactly 0 (singular)
        th2 = max(0.0, 0.3 - 0.03 * k)
        out = rig.step(t, SensorSet(e=(0.003, 0.01, 0.05), theta=(0.5, th2, -0.3), ticks=s.ticks))
        outs.append((th2, out[ARM]))
    for th2, arm in outs:
        assert not arm.safe_stop and all(math.isfinite(v) and abs(v) <= lim + 1e-9 for v in arm.velocity), (th2, arm)
    assert outs[-1][0] == 0.0 and outs[-1][1].near_singular
    rig.fault_named(MANIP, since, 'singular', levels=(WARN,))
    since = rig.mark()
    out = rig.run_good(runs[15:22])
    assert not out[ARM].near_singular and F.is_live(out[ARM])
    rig.status(MANIP, lambda st: st.level == F.OK, since)
    rig.check_invariants()


# --------------------------------------------------------------------------------------- saturation
@pytest.mark.fault_matrix(fault='actuator saturation (large tracking / posture error)',
                          checked='saturated flagged, WARN names it; |th\'| <= max_joint_rate, |tau| <= '
                                  f'max_wheel_torque; back to OK when the error is small; {INV}')
def test_actuator_saturation(rig):
    runs = F.trajectory(24, F.new_run_start())
    rig.run_good(runs[:3])
    # the production sliding mode stays well inside 1.5 N m for any plausible input: a weaker wheel
    # motor (a valid run-time change of limits.max_wheel_torque) makes the wheels saturate too
    old_tau = rig.get_params(PLAT, ['limits.max_wheel_torque'])['limits.max_wheel_torque']
    tau_lim = 0.01
    assert rig.set_params(PLAT, {'limits.max_wheel_torque': tau_lim})[0].successful
    since = rig.mark()
    lim = F.CTRL_LIMITS
    outs = []
    try:
        for t, s in runs[3:12]:                   # 15 cm off the seam, arm far from its good posture
            out = rig.step(t, SensorSet(e=(0.15, 0.15, 1.2), theta=(1.5, 1.5, 0.0), ticks=s.ticks))
            outs.append(out)
        for out in outs:
            arm, tau = out[ARM], out[TAU]
            assert not arm.safe_stop and not tau.safe_stop
            assert all(abs(v) <= lim.max_joint_rate + 1e-9 for v in arm.velocity), arm
            assert abs(tau.right_torque) <= tau_lim + 1e-9 and abs(tau.left_torque) <= tau_lim + 1e-9, tau
        assert any(o[ARM].saturated for o in outs) and any(o[TAU].saturated for o in outs), [
            (list(o[ARM].velocity), o[TAU].right_torque, o[TAU].left_torque) for o in outs]
        rig.fault_named(MANIP, since, 'saturated', levels=(WARN,))
        rig.fault_named(PLAT, since, 'saturated', levels=(WARN,))
    finally:
        assert rig.set_params(PLAT, {'limits.max_wheel_torque': old_tau})[0].successful
    since = rig.mark()
    out = rig.run_good(runs[12:20])
    assert not out[ARM].saturated and not out[TAU].saturated
    rig.status(MANIP, lambda st: st.level == F.OK, since)
    rig.check_invariants()


# --------------------------------------------------------------------------------------- controller killed
@pytest.mark.fault_matrix(fault='a controller process killed (SIGKILL platform_controller) and restarted',
                          checked=f'arm {ZERO_50} of its stale feedback; ERROR names the feedback; '
                                  f'restarted node rejoins, both live again; {INV}')
def test_controller_killed_and_restarted(rig):
    runs = F.trajectory(40, F.new_run_start())
    rig.run_good(runs[:4])
    t_last_fb = runs[3][0]
    victim = rig.ctrl[PLAT]
    victim.signal(signal.SIGKILL)
    victim.popen.wait(10)
    rig.killed.append(victim)
    since = rig.mark()
    for t, s in runs[4:16]:
        rig.probe.publish(t, s)
    t_end = runs[14][0]
    rig.wait(t_end, (ARM,))
    t_detect = t_last_fb + int(F.TIMEOUT_S * NS)
    F.assert_zero_within_50ms(rig.probe.by_stamp[ARM], runs[4][0], t_detect, t_end)
    rig.fault_named(MANIP, since, 'feedback', topics.PLATFORM_MOTION)
    rig.wait(runs[15][0], (ARM,))
    # on the robot the base driver zeroes the wheels when the torque stream stops (driver rows)
    since = rig.mark()
    rig.ctrl[PLAT] = rig.start_controller(PLAT)
    # the killed node's endpoints stay in the DDS graph until their lease expires, so matched counts
    # prove nothing: wait for the new process's first diagnostic, then re-send each first set
    rig.status(PLAT, lambda st: True, since, timeout=30.0)
    rig.rejoin()
    _recovers(rig, F.trajectory(6, F.new_run_start()), reset=False)   # a new run starts unlatched
    rig.check_invariants()


# --------------------------------------------------------------------------------------- recorder killed
@pytest.mark.fault_matrix(fault='the recorder killed with SIGKILL',
                          checked='its bag readable (rosbags, every message) up to the last flush; '
                                  f'controllers unaffected (live); a new recorder records; {INV}')
def test_recorder_sigkill(rig):
    runs = F.trajectory(30, F.new_run_start())
    rig.run_good(runs[:10])
    # the kill comes after a flush that holds messages (flush_period_s 0.1 s): run alone, as the
    # module's first test, the just-started recorder had flushed nothing yet in 2 of 4 runs
    from wmm_sim.bag import BagError

    def flushed() -> int:
        try:
            return F.read_bag_everything(rig.bags[-1], rig.tmp)
        except BagError:            # not even the header on disk yet
            return 0
    F.wait_for(lambda: flushed() > 0, 30.0, rig.probe.spin_once, 'a flush of the recorder with messages',
               rig.report)
    victim = rig.recorder
    victim.signal(signal.SIGKILL)
    victim.popen.wait(10)
    rig.killed.append(victim)
    n_killed = F.read_bag_everything(rig.bags[-1], rig.tmp)
    assert n_killed > 0
    out = rig.run_good(runs[10:15])
    # (seen once in ~10 suites: the restarted platform_controller got every /wmm/wheel_encoders up to
    # the kill, then none stamped runs[10] for its 1.2 s wall wait, while /wmm/joint_states of that
    # stamp came; cause not found: say which node stopped and why)
    assert F.is_live(out[ARM]) and F.is_live(out[TAU]), (
        f'not live after the recorder was killed: arm {out[ARM]}, torque {out[TAU]}; newest statuses: '
        f'{rig.probe.latest_status(MANIP)}; {rig.probe.latest_status(PLAT)}\n' + rig.report())
    since = rig.mark()
    rig.recorder = rig.start_recorder()
    # keep the loop running until the new recorder reports controller commands it wrote
    more = iter(F.trajectory(3000, F.new_run_start()))

    def recorded():
        rig.step(*next(more))
        for arr in rig.probe.diagnostics[since:]:
            for st in arr.status:
                if st.name == topics.RECORDER and any(kv.key == ARM and kv.value.isdigit() and int(kv.value) >= 5
                                                      for kv in st.values):
                    return True
        return False
    F.wait_for(recorded, 30.0, rig.probe.spin_once, 'the new recorder to record commands', rig.report)
    counts = rig.check_invariants()
    assert counts[rig.bags[-1].name] > 0 and counts[rig.bags[-2].name] >= n_killed


# --------------------------------------------------------------------------------------- sim killed
def _start_sim(rig, k: int, executor=None):
    """A lockstep sim run of its own (stamps from 0), once the killed sim has left the graph;
    ``executor``: the sim's --executor (None: its default)."""
    rig.wait_gone(topics.SIM)
    return rig.graph.start('wmm_sim', 'sim', name=topics.SIM, label=f'sim_{k}',
                           extra_args=['--executor', executor] if executor else [], params=dict(
        duration_s=60.0, control_rate_hz=50.0, sensors='ideal', startup_settle_s=0.2,
        expect_subscribers=[f'{topics.TRACKING_ERROR}=2', f'{topics.JOINT_STATES}=2', f'{topics.WHEEL_ENCODERS}=1'],
        expect_publishers=[f'{ARM}=1', f'{TAU}=1'],
        series_path=str(rig.tmp / f'series_{k}.npz'), stats_path=str(rig.tmp / f'stats_{k}.json')))


def _live_sim_steps(rig, n: int, timeout: float = 60.0):
    """Until the controllers answered ``n`` of the sim's stamps with live commands."""
    def ok():
        arm, tau = rig.probe.by_stamp[ARM], rig.probe.by_stamp[TAU]
        return sum(1 for t in arm if t in tau and F.is_live(arm[t]) and not tau[t].safe_stop) >= n
    F.wait_for(ok, timeout, rig.probe.spin_once, f'{n} live lockstep steps with the sim', rig.report)


@pytest.mark.fault_matrix(fault='the sim killed (SIGKILL, lockstep)',
                          checked='controllers survive, ERROR "no control step/waited (wall) ... input", no '
                                  'command without input (the plant is gone; on the robot the drivers zero '
                                  f'on command timeout); a new sim run is served; {INV}')
def test_sim_killed(rig):
    for d in rig.probe.by_stamp.values():
        d.clear()
    sim = _start_sim(rig, 0)
    _live_sim_steps(rig, 20)
    since = rig.mark()
    sim.signal(signal.SIGKILL)
    sim.popen.wait(10)
    rig.killed.append(sim)
    # the kill may cut a sensor set in half: then the wall-clock supervisor names the missing input
    # ('... waited 1.0 s (wall) for /wmm/joint_states ...'), else 'no control step ... input stopped'
    # and either says which inputs still have their publishers matched (a gone source: 0/0)
    for node in (MANIP, PLAT):
        rig.status(node, lambda st: st.level == ERROR and 'publishers matched/discovered: /wmm/' in st.message and (
            'sensor input stopped' in st.message or ('waited' in st.message and '(wall)' in st.message)), since)
    newest = max(rig.probe.by_stamp[ARM])
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        rig.probe.spin_once(0.05)
    assert max(rig.probe.by_stamp[ARM]) == newest      # nothing commanded without input
    check = rig.check_invariants()
    # recovery: a new sim run (stamps from 0 again: both controllers restart on them)
    for d in rig.probe.by_stamp.values():
        d.clear()
    since = rig.mark()
    sim2 = _start_sim(rig, 1)
    _live_sim_steps(rig, 20)
    for node in (MANIP, PLAT):
        rig.status(node, lambda st: st.level != ERROR, since)
    sim2.signal(signal.SIGKILL)                   # (a clean SIGINT stop is the next row)
    sim2.popen.wait(10)
    rig.killed.append(sim2)
    assert check and rig.check_invariants()


@pytest.mark.parametrize('executor', [None, 'events'], ids=['default_executor', 'events_executor'])
@pytest.mark.fault_matrix(fault='the sim stopped with SIGINT mid-run (after a restart of the run)',
                          checked=f'exit 0 (clean shutdown), no traceback; controllers keep running; {INV}')
def test_sim_sigint_mid_run(rig, executor):
    for d in rig.probe.by_stamp.values():
        d.clear()
    sim = _start_sim(rig, 2 if executor is None else 3, executor)
    _live_sim_steps(rig, 20)
    code = sim.stop()
    rig.killed.append(sim)
    assert code == 0, sim.log()[-2000:]
    rig.check_invariants()
