"""One weld on the real-time, per-process sim graph, with a fault in a chosen phase, watched from a probe.

The graph is ``wmm_sim.graph.sim_graph`` in real time with the weld cycle (the sim, both controllers,
the weld supervisor, each its own process: ``make sim ARGS='--realtime --processes'``); the sim's weld
board runs the weld driver's arc interlock. :class:`ArcTrial` sends a weld goal, runs ``fault`` when
``/wmm/cycle`` first shows ``phase`` and records, on the probe's wall clock, every ``/wmm/weld/state``
(the board: contactor, gas), every platform command and every cycle message, so a caller can say when
the arc went off against when the fault came and when the platform was commanded to zero. Used by the
graph tests (what happens) and by the bench (how fast).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, List, Optional, Tuple

from wmm_control import topics
from wmm_test_support.graph_probe import wait_until

LENGTH_M = 0.1


@dataclass
class Timeline:
    """What the probe saw, each with its receive time (time.monotonic)."""

    fault_wall: Optional[float] = None
    weld: List[Tuple[float, object]] = field(default_factory=list)      # (wall, WeldState)
    base: List[Tuple[float, object]] = field(default_factory=list)      # (wall, WheelTorqueCommand)
    cycle: List[Tuple[float, object]] = field(default_factory=list)     # (wall, CycleCommand)

    def first_after(self, series, pred) -> Optional[float]:
        t0 = self.fault_wall
        return next((w for w, m in series if w >= t0 and pred(m)), None)

    @property
    def arc_off_wall(self) -> Optional[float]:
        """The first weld state after the fault with the contactor open."""
        return self.first_after(self.weld, lambda m: not m.arc_on)

    @property
    def motion_zero_wall(self) -> Optional[float]:
        """The first platform command after the fault that commands zero torque."""
        return self.first_after(self.base, lambda m: m.safe_stop or (m.right_torque == 0.0 and m.left_torque == 0.0))

    def arc_on_when_fault(self) -> bool:
        before = [m for w, m in self.weld if w <= self.fault_wall]
        return bool(before) and before[-1].arc_on


class ArcTrial:
    """The graph for one weld; ``sim_params`` override the sim node's parameters."""

    def __init__(self, probe, graph, sim_params: Optional[dict] = None, rate_hz: float = 100.0):
        from rclpy.action import ActionClient
        from wmm_msgs.action import Weld
        from wmm_msgs.msg import CycleCommand, WeldState, WheelTorqueCommand
        from std_msgs.msg import Bool
        from wmm_control.nodes.weld_client import watch_goal_status
        from wmm_sim.graph import SimOptions, sim_graph
        from dataclasses import replace
        self.probe, self.graph = probe, graph
        self.timeline = Timeline()
        specs = sim_graph(SimOptions(realtime=True, cycle='weld', duration_s=120.0, control_rate_hz=rate_hz))
        sim = specs[0]
        specs[0] = replace(sim, parameters={**sim.parameters, **(sim_params or {})})
        self.procs = {s.name: graph.start_spec(s) for s in specs}
        n = probe.node
        tl = self.timeline
        self._pending = None          # (phase, after_s, fault)
        self._due: Optional[float] = None
        n.create_subscription(WeldState, topics.WELD_STATE, lambda m: tl.weld.append((time.monotonic(), m)), 100)
        n.create_subscription(WheelTorqueCommand, topics.BASE_WHEEL_TORQUE_CMD,
                              lambda m: tl.base.append((time.monotonic(), m)), 100)
        n.create_subscription(CycleCommand, topics.CYCLE, self._on_cycle, 100)
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.estop_pub = n.create_publisher(Bool, topics.ESTOP, latched)
        self.Bool, self.Weld = Bool, Weld
        self.client = ActionClient(n, Weld, topics.WELD_ACTION)
        self.goal_status = watch_goal_status(n, topics.WELD_ACTION)

    def _on_cycle(self, m) -> None:
        now = time.monotonic()
        self.timeline.cycle.append((now, m))
        if self._pending is not None and self._due is None and m.phase == self._pending[0]:
            self._due = now + self._pending[1]
            self._fire_due()

    def _fire_due(self) -> None:
        """Run the pending fault once it is due (from the cycle callback, or between spins)."""
        if self._pending is not None and self._due is not None and time.monotonic() >= self._due:
            fault, self._pending = self._pending[2], None
            self.timeline.fault_wall = time.monotonic()
            fault()

    def estop(self, pressed: bool) -> None:
        self.estop_pub.publish(self.Bool(data=pressed))

    def kill(self, name: str) -> Callable[[], None]:
        import signal
        return lambda: self.procs[name].signal(signal.SIGKILL)

    def run(self, phase: str, fault: Callable[[], None], length_m: float = LENGTH_M, timeout_s: float = 120.0,
            after_s: float = 0.0, result: bool = True):
        """Weld; ``fault()`` once ``/wmm/cycle`` is in ``phase`` for ``after_s`` (wall); once the arc is off
        and the platform commanded to zero, returns the action's result (``result=False``: None, e.g. the
        supervisor was killed)."""
        from wmm_control.nodes.weld_client import send_goal
        wait_until(self.client.server_is_ready, 60, self.probe.spin, 'the weld action server',
                   on_timeout=self.graph.report)
        deadline = time.monotonic() + 60
        handle = None
        while handle is None or not handle.accepted:        # accepted once the checks pass
            assert time.monotonic() < deadline, 'no weld goal accepted within 60 s\n' + self.graph.report()
            handle = send_goal(self.client, self.Weld, self.Weld.Goal(length=length_m), self.goal_status,
                               self.probe.spin, lambda: time.monotonic() > deadline)
            if handle is not None and not handle.accepted:
                self.probe.spin(0.5)
        self._pending, self._due = (phase, after_s, fault), None
        tl = self.timeline

        def done():
            self._fire_due()
            return tl.fault_wall is not None and tl.arc_off_wall is not None and tl.motion_zero_wall is not None
        wait_until(done, timeout_s, lambda dt: self.probe.spin(min(dt, 0.005)),
                   f'the fault in {phase}, then the arc off and the platform at zero', on_timeout=self.graph.report)
        if not result:
            return None
        fut = handle.get_result_async()
        wait_until(fut.done, 60, self.probe.spin, 'the weld result', on_timeout=self.graph.report)
        return fut.result().result
