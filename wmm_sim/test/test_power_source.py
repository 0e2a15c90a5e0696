"""The power-source model (wmm_sim.power_source): ignition delay, operating point, gas flow, the faults."""
import pytest

from wmm_sim.power_source import PowerSource, PowerSourceConfig

CFG = PowerSourceConfig(ignition_delay_s=0.1, current_a=150.0, voltage_v=21.0, open_circuit_voltage_v=50.0,
                        gas_flow_delay_s=0.05)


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
