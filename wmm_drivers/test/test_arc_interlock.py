"""ArcInterlock (ROS-free): the arc burns only in its own live weld cycle on a robot that moves."""
import pytest

from wmm_drivers.arc_interlock import ArcInterlock, InterlockConfig

T = 0.01   # one control period


def burning(il: ArcInterlock, t: float = 1.0, phase: str = 'travel', v: float = 0.0075) -> float:
    """Drive ``il`` through a re-arm and a strike into ``phase`` with the arc on; returns the time."""
    il.cycle(True, 1, 'pre_flow', t, post_flow_s=1.5, max_standstill_s=0.3)
    il.motion(0.0, True, False, t)
    assert il.command(True, False, t, 0.0, t) == ''
    il.outputs(t)
    t += T
    il.cycle(True, 1, 'arc_start', t, post_flow_s=1.5, max_standstill_s=0.3)
    il.motion(0.0, True, False, t)
    assert il.command(True, True, t, 0.0, t) == ''
    assert il.outputs(t).arc_on
    t += T
    il.cycle(True, 1, phase, t, post_flow_s=1.5, max_standstill_s=0.3)
    il.motion(v, True, False, t)
    il.command(True, True, t, 0.0, t)
    out = il.outputs(t)
    assert out.arc_on and out.gas_on, out
    return t


def step(il, t, phase='travel', v=0.0075, arc=True, cycle_id=1):
    il.cycle(True, cycle_id, phase, t, post_flow_s=1.5, max_standstill_s=0.3)
    il.motion(v, True, False, t)
    il.command(True, arc, t, 0.0, t)
    return il.outputs(t)


def test_a_live_cycle_keeps_the_arc_on():
    il = ArcInterlock()
    t = burning(il)
    for _ in range(100):
        t += T
        assert step(il, t).arc_on
    assert not il.drops and not il.refusals


@pytest.mark.parametrize('silent', ['command', 'cycle', 'motion'])
def test_a_stream_that_stops_drops_the_arc_within_two_periods_with_post_flow(silent):
    il = ArcInterlock(InterlockConfig(stream_timeout_s=0.02))
    t = burning(il)
    last = t
    while True:
        t += 0.005
        if silent != 'cycle':
            il.cycle(True, 1, 'travel', t, post_flow_s=1.5)
        if silent != 'motion':
            il.motion(0.0075, True, False, t)
        if silent != 'command':
            il.command(True, True, t, 0.0, t)
        out = il.outputs(t)
        if not out.arc_on:
            break
    assert t - last <= 0.02 + 0.005 + 1e-9
    assert out.gas_on and 'arc dropped' in out.reason           # the pool stays shielded
    assert 'post flow' in il.outputs(t + T).reason
    assert il.drops and f'the {silent} stream stopped' in il.last_drop
    # gas until the cycle's post flow (1.5 s) is over, then off; nothing re-strikes
    assert il.outputs(t + 1.4).gas_on and not il.outputs(t + 1.4).arc_on
    assert il.outputs(t + 1.6) == (False, False, il.outputs(t + 1.6).reason)


def test_safe_stop_drops_the_arc_at_once_and_it_needs_a_re_arm():
    il = ArcInterlock()
    t = burning(il) + T
    il.controller('platform', True)
    out = step(il, t)
    assert not out.arc_on and out.gas_on and 'platform controller is in safe stop' in il.last_drop
    il.controller('platform', False)
    t += T
    assert not step(il, t).arc_on            # the stream goes on with arc_on: latched, no re-strike
    t += T
    step(il, t, arc=False)                   # re-armed by arc_on = false
    t += T
    assert step(il, t).arc_on


def test_estop_drops_everything_without_post_flow():
    il = ArcInterlock()
    t = burning(il) + T
    il.set_estop(True)
    assert il.outputs(t) == (False, False, 'e-stop active')
    assert il.outputs(t + 0.5) == (False, False, 'e-stop active')


def test_the_arc_is_held_off_outside_the_arc_phases_without_a_fault():
    il = ArcInterlock()
    t = burning(il, phase='crater_fill', v=0.0) + T
    out = step(il, t, phase='post_flow', v=0.0)           # the cycle's own end, even if arc_on lingers
    assert not out.arc_on and out.gas_on and not il.drops
    il2 = ArcInterlock()
    il2.cycle(True, 1, 'acquire', 0.0)
    il2.motion(0.0, True, False, 0.0)
    il2.command(False, False, 0.0, 0.0, 0.0)
    il2.command(True, True, 0.01, 0.0, 0.01)               # a strike the cycle did not ask for
    assert not il2.outputs(0.01).arc_on and not il2.drops


def test_standstill_in_travel_beyond_the_schedule_drops_the_arc():
    il = ArcInterlock()
    t = burning(il, v=0.0)                                  # travel starts from standstill
    while t < 1.25:
        t += T
        assert step(il, t, v=0.0).arc_on                    # within max_standstill_s (0.3 s) of travel start
    t += T
    assert step(il, t, v=0.0075).arc_on                     # moving
    stopped = t + T
    while True:
        t += T
        if not step(il, t, v=0.0).arc_on:
            break
    assert 0.3 <= t - stopped <= 0.3 + 2 * T and 'stood still' in il.last_drop


def test_the_cycle_caps_are_the_configurations():
    il = ArcInterlock(InterlockConfig(max_standstill_s=0.1))
    t = burning(il, v=0.0)
    start = t
    while step(il, t + T, v=0.0).arc_on:
        t += T
    assert t - start <= 0.1 + T                             # the cycle asked 0.3 s, the cap is 0.1


def test_a_new_cycle_id_with_the_arc_on_drops_it():
    il = ArcInterlock()
    t = burning(il) + T
    out = step(il, t, cycle_id=2)
    assert not out.arc_on and 'cycle changed' in il.last_drop


@pytest.mark.parametrize('stamp, age, key', [(None, None, 'unstamped'), (5.0, 0.6, 'stale'),
                                             (5.0, -0.6, 'stale'), (5.0, float('nan'), 'stale')])
def test_stale_and_unstamped_commands_are_refused_and_counted(stamp, age, key):
    il = ArcInterlock(InterlockConfig(command_timeout_s=0.5))
    assert il.command(True, False, stamp, age, 0.0)
    assert il.refusals[key] == 1 and il.gate.commands == 0


def test_a_command_not_newer_than_the_last_is_refused():
    il = ArcInterlock()
    assert il.command(True, False, 2.0, 0.0, 0.0) == ''
    assert 'not newer' in il.command(True, True, 2.0, 0.0, 0.01)
    assert 'not newer' in il.command(True, True, 1.9, 0.1, 0.02)
    assert il.refusals['not_newer'] == 2 and il.gate.last_command == (True, False)


def test_an_authority_fault_drops_the_arc_with_post_flow_and_latches():
    il = ArcInterlock()
    t = burning(il) + T
    il.authority_fault('two publishers on /wmm/weld/command', t)
    out = step(il, t)
    assert not out.arc_on and il.refusals['authority'] == 1 and 'two publishers' in il.last_drop
    assert step(il, t + 2.0).gas_on is False                 # after the post flow: all off while it lasts
    il.clear_fault()
    step(il, t + 2.01, arc=False)
    assert step(il, t + 2.02).arc_on


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match='stream_timeout_s'):
        InterlockConfig(stream_timeout_s=0.0)
    with pytest.raises(ValueError, match='post_flow_s'):
        InterlockConfig(post_flow_s=float('nan'))


def test_a_safe_stop_at_the_seams_end_does_not_cut_the_crater_fill():
    """At the seam's end the arm stops on the lost seam (safe stop) while the cycle ramps down and fills
    the crater: the arc burns on; the same safe stop in travel drops it."""
    il = ArcInterlock()
    t = burning(il, phase='ramp_down', v=0.002) + T
    il.controller('arm', True)
    assert step(il, t, phase='ramp_down', v=0.001).arc_on
    assert step(il, t + T, phase='crater_fill', v=0.0).arc_on
    assert not il.drops
    assert not step(il, t + 2 * T, phase='travel', v=0.0075).arc_on
    assert 'arm controller is in safe stop' in il.last_drop


def test_a_safe_stop_waits_for_the_cycle_of_its_own_step():
    """The arm's safe stop of step t_k may come before the supervisor's cycle of t_k: judged against that
    cycle's phase once it is in (ramp down at the seam's end: burns on; still travel: dropped)."""
    for next_phase, burns in (('ramp_down', True), ('travel', False)):
        il = ArcInterlock()
        t = burning(il)
        for _ in range(3):
            t += T
            il.cycle(True, 1, 'travel', t, stamp_s=t)
            il.motion(0.0075, True, False, t)
            il.command(True, True, t, 0.0, t)
            assert il.outputs(t).arc_on
        t += T
        il.controller('arm', True, stamp_s=t)                  # the answer to t_k, before the cycle of t_k
        assert il.outputs(t).arc_on, 'judged against the cycle of t_{k-1}'
        il.cycle(True, 1, next_phase, t, stamp_s=t)
        il.motion(0.0075, True, False, t)
        il.command(True, True, t, 0.0, t)
        assert il.outputs(t).arc_on == burns, next_phase
