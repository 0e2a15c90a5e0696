"""weld_supervisor's status on /diagnostics while idle: a change of the goal checks is published by the
step that saw it (an operator, run_sim's included, waits for 'checks: pass' before it sends a goal, and
a lockstep sim holds at t_1 meanwhile; the 1 Hz status alone held make sim up to a second), and a
check flapping at the sensor rate gives at most one status per STATUS_ON_CHANGE_MIN_S, but for the
first 'pass' since start-up or the last goal. The node is
stepped directly, its wall clock and the checks are the test's, and no executor runs (no 1 Hz timer)."""
import types

import pytest

pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402

FAIL = 'check failed: weld board ready'


@pytest.fixture
def rig(rclpy_session, monkeypatch):
    from wmm_control.nodes import weld_supervisor as ws
    wall = [100.0]
    monkeypatch.setattr(ws, 'time', types.SimpleNamespace(monotonic=lambda: wall[0]))
    node = ws.WeldSupervisorNode()
    checks = [FAIL]
    monkeypatch.setattr(ws, 'check_reason', lambda inputs: checks[0])
    published = []

    def record(arr):
        for st in arr.status:
            published.append((wall[0], {kv.key: kv.value for kv in st.values}['checks']))
    monkeypatch.setattr(node._diag_pub, 'publish', record)
    steps = [0]

    def step(dt_wall=0.01):
        """One idle step 10 ms (sim and wall) after the previous one."""
        steps[0] += 1
        wall[0] += dt_wall
        node._step(steps[0] * 0.01, Time(sec=0, nanosec=steps[0] * 10_000_000))
    yield types.SimpleNamespace(node=node, ws=ws, wall=wall, checks=checks, published=published, step=step)
    node.destroy_node()


def test_the_step_that_sees_the_checks_pass_publishes_it(rig):
    rig.step()
    assert rig.published == [(rig.wall[0], FAIL)]           # the first idle step says what it sees
    for _ in range(20):                                     # unchanged: nothing more (the 1 Hz does it)
        rig.step()
    assert len(rig.published) == 1
    rig.checks[0] = ''
    rig.step()
    assert rig.published[-1] == (rig.wall[0], 'pass')


def test_the_first_pass_is_said_at_once_and_a_later_one_by_the_timer_when_the_sim_holds(rig):
    """Lockstep: t_0 fails (no command of t_0 yet), t_1 passes a few ms later, then the sim holds (no
    step) until a goal comes. That first pass goes out at once, inside the rate limit; a pass after a
    failing check again waits STATUS_ON_CHANGE_MIN_S after the last status, sent by the timer's flush."""
    rig.step()
    rig.checks[0] = ''
    rig.step(dt_wall=0.002)
    assert [c for _, c in rig.published] == [FAIL, 'pass']  # the operator's go, not held back
    rig.checks[0] = FAIL
    rig.step(dt_wall=0.002)
    rig.checks[0] = ''
    rig.step(dt_wall=0.002)
    assert [c for _, c in rig.published] == [FAIL, 'pass']  # too soon after the last one
    rig.wall[0] += rig.ws.STATUS_ON_CHANGE_MIN_S
    rig.node._flush_status()                                # the timer, while no step comes
    assert [c for _, c in rig.published] == [FAIL, 'pass', 'pass']
    rig.wall[0] += 1.0
    rig.node._flush_status()
    assert len(rig.published) == 3                          # said once


def test_after_a_goal_the_first_pass_is_said_at_once_again(rig):
    rig.step()
    rig.checks[0] = ''
    rig.step(dt_wall=0.002)
    from rclpy.action import GoalResponse
    from wmm_msgs.action import Weld
    assert rig.node._on_goal(Weld.Goal(length=0.01)) == GoalResponse.ACCEPT
    rig.node.cycle = None            # ... and the weld is over: idle again (its cycle is not stepped here)
    rig.checks[0] = FAIL
    rig.step(dt_wall=0.002)
    rig.checks[0] = ''
    rig.step(dt_wall=0.002)
    assert [c for _, c in rig.published] == [FAIL, 'pass', 'pass']


def test_a_flapping_check_is_rate_limited_and_its_last_value_said(rig):
    rig.step()
    for k in range(100):                                    # 1 s of a check that flips every step
        rig.checks[0] = '' if k % 2 == 0 else FAIL
        rig.step()
    times = [w for w, _ in rig.published[2:]]              # after the first fail and the first pass
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert len(rig.published) <= 2 + 1.0 / rig.ws.STATUS_ON_CHANGE_MIN_S + 1
    assert min(gaps) >= rig.ws.STATUS_ON_CHANGE_MIN_S - 1e-9
    rig.checks[0] = ''
    for _ in range(int(rig.ws.STATUS_ON_CHANGE_MIN_S / 0.01) + 1):
        rig.step()
    assert rig.published[-1][1] == 'pass'                   # the settled value is said

