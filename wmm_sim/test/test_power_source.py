"""The power-source model (wmm_sim.power_source): ignition delay, operating point, gas flow, the faults."""
import pytest

from wmm_sim.power_source import PowerSource, PowerSourceConfig

CFG = PowerSourceConfig(ignition_delay_s=0.1, current_a=150.0, voltage_v=21.0, open_circuit_voltage_v=50.0,
                        gas_flow_delay_s=0.05, current_noise_a=0.0, voltage_noise_v=0.0)


def test_off_at_start():
    st = PowerSource(CFG).state(0.0)
    assert not (st.gas_on or st.gas_flow or st.arc_on or st.arc_established or st.arc_lost)
    assert (st.current, st.voltage) == (0.0, 0.0)


def test_gas_flow_follows_the_valve_after_its_delay():
    ps = PowerSource(CFG)
    ps.set_outputs(True, False, 1.0)
    assert ps.state(1.04).gas_on and not ps.state(1.04).gas_flow
    assert ps.state(1.05).gas_flow
    ps.set_outputs(True, False, 1.5)                  # repeating the state does not restart the delay
    assert ps.state(1.5).gas_flow
    ps.set_outputs(False, False, 2.0)
    assert not ps.state(2.0).gas_flow


def test_ignition_delay_then_operating_point_then_off():
    ps = PowerSource(CFG)
    ps.set_outputs(True, True, 2.0)
    st = ps.state(2.05)
    assert st.arc_on and not st.arc_established and (st.current, st.voltage) == (0.0, 50.0)   # open circuit
    ps.set_outputs(True, True, 2.08)                  # repeated command: same strike
    st = ps.state(2.1)
    assert st.arc_established and (st.current, st.voltage) == (150.0, 21.0)
    assert ps.state(3.1).burned_s == pytest.approx(1.0)
    ps.set_outputs(True, False, 3.5)
    st = ps.state(3.5)
    assert not st.arc_on and not st.arc_established and (st.current, st.voltage) == (0.0, 0.0)
    assert ps.strikes == 1


def test_no_ignition_fails_the_next_strikes_only():
    ps = PowerSource(CFG)
    ps.inject('no_ignition', 0.0, count=2)
    for k in range(2):
        ps.set_outputs(True, True, 10.0 * k)
        st = ps.state(10.0 * k + 5.0)
        assert st.arc_on and not st.arc_established and st.current == 0.0 and st.voltage == 50.0
        assert not st.arc_lost                        # never burned: not "lost"
        ps.set_outputs(True, False, 10.0 * k + 6.0)
    ps.set_outputs(True, True, 30.0)
    assert ps.state(30.1).arc_established
    assert ps.ignition_failures == 2


def test_arc_drop_while_burning_goes_out_now_and_stays_out():
    ps = PowerSource(CFG)
    ps.set_outputs(True, True, 0.0)
    assert ps.state(1.0).arc_established
    ps.inject('arc_drop', 1.0)
    st = ps.state(1.0)
    assert st.arc_on and not st.arc_established and st.arc_lost and st.current == 0.0 and st.voltage == 50.0
    assert st.burned_s == pytest.approx(0.9)
    ps.set_outputs(True, True, 2.0)                   # contactor still closed: no re-strike by itself
    assert not ps.state(5.0).arc_established and ps.state(5.0).arc_lost
    ps.set_outputs(True, False, 6.0)                  # opened: the fault clears, a new strike works
    assert not ps.state(6.0).arc_lost
    ps.set_outputs(True, True, 7.0)
    assert ps.state(7.1).arc_established


def test_arc_drop_armed_before_the_weld_hits_the_next_arc_after_a_while():
    ps = PowerSource(CFG)
    ps.inject('arc_drop', 0.0, after=0.5)
    ps.set_outputs(True, True, 1.0)
    assert ps.state(1.1).arc_established and ps.state(1.59).arc_established
    assert ps.state(1.6).arc_lost and not ps.state(1.6).arc_established
    ps.set_outputs(False, False, 2.0)
    ps.set_outputs(True, True, 3.0)                   # one-shot: the next arc burns on
    assert ps.state(10.0).arc_established


@pytest.mark.parametrize('kw', [dict(ignition_delay_s=-1.0), dict(current_a=float('nan')),
                                dict(voltage_v=float('inf'))])
def test_bad_config_names_the_field(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        PowerSourceConfig(**kw)


def test_unknown_fault_is_refused():
    with pytest.raises(ValueError, match='unknown power-source fault'):
        PowerSource().inject('meltdown', 0.0)


def test_the_sims_weld_board_obeys_the_gate_and_reads_through_the_drivers_conversion():
    from wmm_drivers import conversions as C
    from wmm_sim.power_source import parse_fault
    from wmm_sim.sim_core import WeldIO
    from types import SimpleNamespace
    io = WeldIO(CFG, timeout_s=0.5)
    r = io.sample(wall=0.0, t=0.0)
    assert not (r.gas_on or r.arc_on) and r.valid and not io.blocked

    def live(wall, t, phase):          # the interlock's other inputs: a live cycle on a moving robot
        io.cycle(SimpleNamespace(enable=True, cycle_id=1, phase=phase), wall, t)
        io.motion(0.0, True, False, wall)
    live(0.0, 1.0, 'pre_flow')
    io.command(True, False, wall=0.0, t=1.0)
    live(0.1, 1.1, 'arc_start')
    io.command(True, True, wall=0.1, t=1.1)
    live(0.11, 1.11, 'arc_start')
    io.command(True, True, wall=0.11, t=1.11)
    r = io.sample(wall=0.12, t=1.25)
    assert r.arc_established and r.current == pytest.approx(150.0, abs=C.WeldCalibration().current_gain)
    assert r.voltage == pytest.approx(21.0, abs=C.WeldCalibration().voltage_gain)
    r = io.sample(wall=0.15, t=1.3)                         # 40 ms (wall) without a command: the arc drops
    assert not (r.arc_on or r.arc_established) and r.gas_on and io.blocked and 'arc dropped' in io.reason
    assert 'the command stream stopped' in io.interlock.last_drop
    r = io.sample(wall=1.2, t=1.35)                         # stale, and the post flow (1 s) is over
    assert not (r.gas_on or r.arc_on or r.arc_established) and io.blocked and 'no weld command' in io.reason
    live(1.3, 1.4, 'arc_start')
    io.command(True, False, wall=1.3, t=1.4)                # re-arm
    live(1.31, 1.5, 'arc_start')
    io.command(True, True, wall=1.31, t=1.5)
    io.estop(True, wall=1.32, t=1.55)
    r = io.sample(wall=1.33, t=1.7)
    assert not r.arc_on and not r.gas_on and io.blocked and io.reason == 'e-stop active'
    assert parse_fault('no_ignition:2') == ('no_ignition', 2, 0.0)
    assert parse_fault('arc_drop:1.5') == ('arc_drop', 1, 1.5)
    for bad in ('meteor', 'arc_drop:x', 'arc_drop:-1', 'no_ignition:1:2'):
        with pytest.raises(ValueError):
            parse_fault(bad)


def test_the_arc_follows_the_setpoints_with_noise_and_a_drift():
    cfg = PowerSourceConfig(ignition_delay_s=0.1, current_a=150.0, voltage_v=21.0, current_noise_a=1.0,
                            voltage_noise_v=0.1, seed=3)
    ps = PowerSource(cfg)
    ps.set_setpoints(200.0, 25.0)
    ps.set_outputs(True, True, 0.0)
    ts = [0.2 + 0.01 * k for k in range(400)]
    cur = [ps.state(t).current for t in ts]
    volt = [ps.state(t).voltage for t in ts]
    mean = lambda xs: sum(xs) / len(xs)
    sd = lambda xs: (sum((x - mean(xs)) ** 2 for x in xs) / len(xs)) ** 0.5
    assert mean(cur) == pytest.approx(200.0, abs=0.3) and 0.8 < sd(cur) < 1.2
    assert mean(volt) == pytest.approx(25.0, abs=0.03) and 0.08 < sd(volt) < 0.12
    assert ps.state(0.5) == ps.state(0.5)                     # deterministic in t
    ps.set_voltage_offset(6.0)
    assert mean([ps.state(t).voltage for t in ts]) == pytest.approx(31.0, abs=0.03)
    ps.set_voltage_offset(0.0)
    ps.set_setpoints(0.0, float('nan'))                       # none: the power source's own setting
    assert mean([ps.state(t).current for t in ts]) == pytest.approx(150.0, abs=0.3)
    assert mean([ps.state(t).voltage for t in ts]) == pytest.approx(21.0, abs=0.03)
    ps.set_outputs(True, False, 5.0)
    assert ps.state(5.1).current == 0.0 and ps.state(5.1).voltage == 0.0    # no arc: no noise either
