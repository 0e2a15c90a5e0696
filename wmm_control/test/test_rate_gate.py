"""rate_gate.py: the weld feedback's limit in ROS time and in wall time, phase changes always."""
import math

import pytest

from wmm_control.rate_gate import RateGate


def sent(gate, events):
    """The (key, t, wall) events the gate lets through, marking each."""
    out = []
    for key, t, wall in events:
        if gate.due(key, t, wall):
            gate.mark(key, t, wall)
            out.append((key, t, wall))
    return out


@pytest.mark.parametrize('jitter', [0.0, 0.003])
def test_real_time_one_event_per_period(jitter):
    """100 Hz for 1 s, the wall time of each step off its stamp by up to +-jitter: every 10th step."""
    g = RateGate(0.1)
    events = [('travel', k * 0.01, 100.0 + k * 0.01 + (jitter if k % 20 == 0 else -jitter))
              for k in range(100)]
    assert [round(t, 2) for _, t, _ in sent(g, events)] == [round(0.1 * k, 2) for k in range(10)]


def test_lockstep_at_15x_is_limited_by_the_wall_clock():
    """1500 steps of 10 ms sim time in one wall second: 10 feedbacks, not 150."""
    g = RateGate(0.1)
    events = [('travel', k * 0.01, k * 0.01 / 15) for k in range(1500)]
    out = sent(g, events)
    assert len(out) == 12       # every 0.09 s of wall time (WALL_SLACK)
    walls = [w for _, _, w in out]
    assert all(b - a >= 0.09 - 1e-9 for a, b in zip(walls, walls[1:]))


def test_a_stalled_sim_clock_sends_nothing_more():
    g = RateGate(0.1)
    assert len(sent(g, [('travel', 1.0, 10.0 + k) for k in range(5)])) == 1


def test_a_key_change_always_passes_and_reset_rearms():
    g = RateGate(0.1)
    out = sent(g, [('acquire', 0.0, 0.0), ('pre_flow', 0.001, 0.001), ('pre_flow', 0.002, 0.002),
                   ('arc_start', 0.003, 0.003)])
    assert [k for k, _, _ in out] == ['acquire', 'pre_flow', 'arc_start']
    assert not g.due('arc_start', 0.004, 0.004)
    g.reset()
    assert g.key is None and g.due('arc_start', 0.004, 0.004)


@pytest.mark.parametrize('period', [0.0, -1.0, math.nan, math.inf])
def test_bad_period_is_refused(period):
    with pytest.raises(ValueError, match='period_s'):
        RateGate(period)
