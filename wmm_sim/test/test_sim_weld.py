"""The sim node's weld board (not HIL): /wmm/weld/command and /wmm/estop in, /wmm/weld/state out,
through the weld driver's gate and conversions (wmm_sim.sim_core.WeldIO) around the power-source
model; the power-source faults by parameter. Real-time mode with no controllers: the weld topics are
outside the control step, so they work whatever the step does."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from wmm_control import topics
from wmm_test_support.graph_probe import wait_until

sys.path.insert(0, str(Path(__file__).parent))
from test_emulators_node import _set  # noqa: E402

pytestmark = pytest.mark.graph


def test_sim_weld_board_strikes_obeys_estop_and_stale_and_takes_faults(ros_graph, ros_node, tmp_path, request):
    from std_msgs.msg import Bool
    from diagnostic_msgs.msg import DiagnosticArray
    from wmm_msgs.msg import WeldState
    from wmm_test_support.weld_standin import SupervisorStandIn
    states = ros_node.collect(topics.WELD_STATE, WeldState)
    diags = ros_node.collect(topics.DIAGNOSTICS, DiagnosticArray)
    estop = ros_node.node.create_publisher(Bool, topics.ESTOP, topics.QOS_DEPTH)
    # the sim's weld board takes the weld driver's rules: commands from the weld supervisor only, the arc in a
    # live cycle; this test's stand-in streams from a test process (its scheduling, not the robot's 2 periods)
    sup = SupervisorStandIn(ros_node)
    request.addfinalizer(sup.close)
    sup.setpoints, sup.post_flow_s = (150.0, 21.0), 0.2          # the procedure's, with the command
    # stamped on the sim's clock, as the supervisor does (use_sim_time): the latest t_k the board sampled
    sup.stamp_fn = lambda: states[-1].header.stamp if states else None
    ros_graph.start('wmm_sim', 'sim', name=topics.SIM, params=dict(
        mode='realtime', duration_s=120.0, control_rate_hz=50.0, sensors='ideal', startup_settle_s=0.1,
        weld_command_timeout_s=0.3, arc_stream_timeout_s=0.3, expect_subscribers=[f'{topics.WELD_STATE}=1'],
        expect_publishers=[f'{topics.WELD_COMMAND}=1']))
    ros_node.wait_for_messages(topics.WELD_STATE, 3, graph=ros_graph)
    first = states[-1]
    assert not (first.gas_on or first.arc_on or first.arc_established) and first.valid

    def stream(gas, arc, pred, what):
        sup.resume()
        sup.want(gas, arc)
        wait_until(lambda: bool(states) and pred(states[-1]), 20, ros_node.spin, what, on_timeout=ros_graph.report)

    stream(True, False, lambda s: s.gas_on and s.gas_flow and not s.arc_on, 'gas on, flowing')
    stream(True, True, lambda s: s.arc_established, 'arc established')
    # the read-back follows the setpoints, with the power source's noise (sd 1 A, 0.1 V)
    stream(True, True, lambda s: sum(m.arc_established for m in states) >= 20,
           '20 samples with the arc established')
    arcs = [m for m in states if m.arc_established][-20:]
    assert sum(m.current for m in arcs) / 20 == pytest.approx(150.0, abs=1.5)
    assert sum(m.voltage for m in arcs) / 20 == pytest.approx(21.0, abs=0.15)
    assert len({m.current for m in arcs}) > 1           # noise, not a constant
    assert any(m.arc_on and not m.arc_established and m.voltage == pytest.approx(55.0, abs=0.01) for m in states)
    # stamps are the sim's t_k (sequence = k)
    assert all(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec == m.sequence * 20_000_000
               for m in states[-5:])

    # the supervisor goes silent: the arc off (gas post flow), then both off, blocked until re-armed
    sup.silence()
    wait_until(lambda: not states[-1].arc_on and states[-1].command_blocked and not states[-1].gas_on
               and 'no weld command' in states[-1].reason, 10, ros_node.spin, 'stale: off')
    assert 'no weld command' in states[-1].reason and not states[-1].gas_on
    stream(True, True, lambda s: 're-arm' in s.reason and not s.arc_on, 'no re-strike on a resumed stream')
    stream(True, False, lambda s: s.gas_on and not s.command_blocked, 're-armed')
    stream(True, True, lambda s: s.arc_established, 'arc again')

    # e-stop: off while the command still asks for the arc
    estop.publish(Bool(data=True))
    stream(True, True, lambda s: not s.arc_on and not s.gas_on and 'e-stop' in s.reason, 'e-stop: off')
    estop.publish(Bool(data=False))
    stream(True, False, lambda s: s.gas_on and not s.command_blocked, 're-armed after the e-stop')

    # power-source faults by parameter
    refused = _set(ros_node, ros_graph, 'weld_inject', 'meltdown', node=topics.SIM)
    assert not refused.successful and 'weld fault' in refused.reason
    refused = _set(ros_node, ros_graph, 'weld_inject', 'arc_drop@x', node=topics.SIM)
    assert not refused.successful and 'distance' in refused.reason, refused.reason
    assert _set(ros_node, ros_graph, 'weld_inject', 'no_ignition', node=topics.SIM).successful
    n = len(states)
    stream(True, True, lambda s: sum(1 for m in states[n:] if m.arc_on) > 30, 'contactor closed for 30 steps')
    assert not any(m.arc_established for m in states[n:])          # 0.6 s >> the 0.12 s ignition delay
    stream(True, False, lambda s: not s.arc_on, 'contactor open')
    stream(True, True, lambda s: s.arc_established, 'the next strike ignites')
    assert _set(ros_node, ros_graph, 'weld_inject', 'arc_drop', node=topics.SIM).successful
    stream(True, True, lambda s: s.board_fault and s.arc_on and not s.arc_established and s.current == 0.0,
           'arc lost with the contactor closed')

    def sim_says_lost():
        for arr in reversed(diags):
            for st in arr.status:
                if st.name == topics.SIM:
                    return {kv.key: kv.value for kv in st.values}.get('weld_arc_lost') == 'True'
        return False
    stream(True, True, lambda s: sim_says_lost(), 'the arc loss in the sim diagnostics')
    ros_graph.assert_alive()
