"""board_faults: the --board-fault texts, and the faults applied to the power source by the distance
travelled since the arc was struck."""
import pytest

from wmm_sim.board_faults import BoardFault, FaultSchedule, parse
from wmm_sim.power_source import PowerSource, PowerSourceConfig

QUIET = PowerSourceConfig(ignition_delay_s=0.1, current_noise_a=0.0, voltage_noise_v=0.0)


def test_parse():
    assert parse('voltage_drift@0.10:0.02') == BoardFault('voltage_drift', 0.10, 0.02, 6.0)
    assert parse('voltage_drift@0.1:0.02:-4') == BoardFault('voltage_drift', 0.1, 0.02, -4.0)
    assert parse(' arc_loss@0.2 ') == BoardFault('arc_loss', 0.2)
    assert parse('voltage_drift@0.1:0.02').text() == 'voltage_drift@0.1:0.02:6'


@pytest.mark.parametrize('text, words', [
    ('voltage_drift', 'expected'), ('drift@0.1:0.1', 'expected'), ('voltage_drift@0.1', 'LENGTH_M > 0'),
    ('voltage_drift@0.1:0', 'LENGTH_M > 0'), ('voltage_drift@x:1', 'numbers'), ('arc_loss@0.1:2', 'one distance'),
    ('arc_loss@-1', 'one distance'), ('arc_loss@nan', 'finite')])
def test_parse_refuses_with_the_reason(text, words):
    with pytest.raises(ValueError) as e:
        parse(text)
    assert words in str(e.value) and text in str(e.value)


def _run(schedule, s_of_t, t_end=3.0, dt=0.01):
    ps = PowerSource(QUIET)
    ps.set_setpoints(160.0, 22.0)
    ps.set_outputs(True, True, 0.0)
    out = []
    k = 0
    while k * dt <= t_end:
        t = k * dt
        schedule.apply(ps, s_of_t(t), t)
        out.append((t, schedule.distance, ps.state(t)))
        k += 1
    return out


def test_a_voltage_drift_over_its_stretch_from_the_strike():
    # the torch is at s = 0.5 m of the seam when the arc is established at 0.1 s, then runs at 10 mm/s
    sch = FaultSchedule.from_texts(['voltage_drift@0.010:0.005'])
    rows = _run(sch, lambda t: 0.5 + 0.01 * max(0.0, t - 0.1))
    assert sch.origin == pytest.approx(0.5)
    for t, d, st in rows:
        if not st.arc_established:
            continue
        want = 28.0 if 0.010 <= d < 0.015 else 22.0
        assert st.voltage == pytest.approx(want), (t, d)
    assert any(st.voltage == pytest.approx(28.0) for _, _, st in rows)


def test_an_arc_loss_at_its_distance_puts_the_arc_out_with_the_contactor_closed():
    sch = FaultSchedule.from_texts(['arc_loss@0.01'])
    rows = _run(sch, lambda t: 0.01 * max(0.0, t - 0.1))
    lost = [(t, d) for t, d, st in rows if st.arc_lost]
    assert lost and lost[0][1] == pytest.approx(0.01, abs=1e-3)
    assert all(st.arc_on and not st.arc_established for t, d, st in rows if t >= lost[0][0])
    assert sch.fired == [True]
