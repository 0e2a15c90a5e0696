"""The arc on the real-time, per-process weld graph (``make sim ARGS='--realtime --processes'``): a
supervisor killed in travel and an e-stop drop the arc through the weld board's interlock.

The sim's weld board is the weld driver's interlock (wmm_drivers.arc_interlock). Its command timeout is
raised to 5 s here, so the arc going off within the run can only be the interlock's doing (today's
stream rule, two control periods), not the stale-command rule; how fast it goes off is the bench's
figure (bench/bench_arc_interlock.py), not a test's.
"""
import pytest

from wmm_control import topics

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


def _trial(ros_node, ros_graph):
    from wmm_test_support.arc_trials import ArcTrial
    return ArcTrial(ros_node, ros_graph, sim_params={'weld_command_timeout_s': 5.0})


def test_a_supervisor_killed_in_travel_drops_the_arc_with_post_flow(ros_node, ros_graph):
    trial = _trial(ros_node, ros_graph)
    trial.run('travel', trial.kill(topics.WELD_SUPERVISOR), after_s=0.5, result=False)
    tl = trial.timeline
    assert tl.arc_on_when_fault(), 'the arc burned in travel when the supervisor was killed'
    off = next(m for w, m in tl.weld if w == tl.arc_off_wall)
    assert 'stream stopped' in off.reason, off.reason
    # the pool cools shielded: gas on after the arc went off, with no supervisor left to ask for it
    assert off.gas_on, off
    later = [m for w, m in tl.weld if w > tl.arc_off_wall]
    assert later and not any(m.arc_on for m in later), 'the arc came back without its supervisor'


# how long into each arc phase the e-stop comes [s] (ramp down and crater fill are short)
ESTOP_AFTER_S = {'arc_start': 0.05, 'travel': 0.5, 'ramp_down': 0.1, 'crater_fill': 0.1}


@pytest.mark.parametrize('phase', list(ESTOP_AFTER_S))
def test_an_estop_in_an_arc_phase_drops_arc_and_gas_and_aborts(ros_node, ros_graph, phase):
    from wmm_msgs.action import Weld
    trial = _trial(ros_node, ros_graph)
    res = trial.run(phase, lambda: trial.estop(True), after_s=ESTOP_AFTER_S[phase])
    assert res.outcome == Weld.Result.ABORTED and 'e-stop' in res.reason, res.reason
    tl = trial.timeline
    assert tl.arc_on_when_fault()
    off = next(m for w, m in tl.weld if w == tl.arc_off_wall)
    assert not off.gas_on and 'e-stop' in off.reason, off       # no post flow on e-stop: everything off


def test_a_second_weld_supervisor_in_the_graph_drops_the_arc(ros_node, ros_graph):
    """The sim's weld board takes the weld driver's publisher rule: a node started with the supervisor's
    name beside the real one is a fault (outputs off), whatever it publishes."""
    import rclpy
    from wmm_msgs.msg import WeldCommand
    trial = _trial(ros_node, ros_graph)
    made = {}

    def impostor():
        made['node'] = rclpy.create_node(topics.WELD_SUPERVISOR, context=ros_node.node.context)
        made['pub'] = made['node'].create_publisher(WeldCommand, topics.WELD_COMMAND, topics.QOS_DEPTH)
    try:
        res = trial.run('travel', impostor, after_s=0.5)
        tl = trial.timeline
        assert tl.arc_on_when_fault()
        off = next(m for w, m in tl.weld if w == tl.arc_off_wall)
        assert 'publishers' in off.reason, off.reason
        assert res.outcome != 0, 'the weld went on with two supervisors in the graph'
    finally:
        if made:
            made['node'].destroy_node()
