"""One weld cycle in-process, without ROS: :mod:`wmm_sim.closed_loop` + the weld supervisor's maths +
the power source (ROS-free; ``make sim --sweep`` runs its cases with it).

Per control step k (t_k = k T), as the lockstep graph with the weld supervisor does:

1. the controllers step on the sensors of t_k with the cycle's output of t_{k-1}: enabled, the arm
   tracks the reference at its v_R (``set_reference_speed``, as CycleCommand.v_r); disabled, both hold
   still (zero commands, no safe stop), their maths reset when the hold starts and their commands
   ramped (``wmm_control.resume``) when it ends, as the nodes' ``require_cycle`` gate does;
2. the supervisor's :class:`~wmm_control.weld_monitor.CycleMonitor` hears the sensors of t_k (E_T, the
   touch sensor's calibrated readings, the joint angles, the encoders), the controllers' answers
   (commands, safe stops, the platform's measured motion) and the power source's state at t_k; the
   distance along the seam is the reference's (``s_ref``), as the node sets it;
3. :class:`~wmm_control.weld_cycle.WeldCycle` steps at t_k; its gas and arc switch the power source at t_k.

The goal is accepted at t_0. The run ends when the cycle is done, or at the scenario's duration (then
:attr:`WeldLoop.cut`). :func:`run_weld` returns the series (with ``wmm_sim.series.CYCLE_SIGNALS``) and
the action's result as ``make sim``'s operator keeps it.
"""
from __future__ import annotations

from typing import Dict, Optional, Tuple

import numpy as np

from wmm_control.resume import ResumeRamp
from wmm_control.weld_cycle import OUTCOME_NAMES, PHASES, WeldCycle, resolve_goal
from wmm_control.weld_monitor import CycleMonitor, MonitorConfig
from wmm_control.weld_schedule import DEFAULT_NAME, default_path, load_schedules

from .closed_loop import ClosedLoop
from .power_source import PowerSource
from .scenario import Scenario
from .series import CYCLE_BOOL, CYCLE_SIGNALS


class WeldLoop:
    """One scenario welding one goal (``speed`` [m/s] 0 = the schedule's / the profile's, ``length``
    [m] 0 = to the seam's end, ``schedule`` by name from the schedules file)."""

    def __init__(self, scenario: Scenario, speed: float = 0.0, length: float = 0.0, schedule: str = ''):
        self.loop = ClosedLoop(scenario)
        self.scenario = scenario
        sched = load_schedules(str(default_path()))[schedule or DEFAULT_NAME]
        self.goal = resolve_goal(float(speed), float(length), sched, scenario.control_profile.v_R)
        self.cycle = WeldCycle(sched, self.goal)
        self.power = PowerSource()
        ramp_s = scenario.control_profile.safety.resume_ramp_s
        self.loop.ramps = (ResumeRamp(ramp_s), ResumeRamp(ramp_s))
        self.monitor: Optional[CycleMonitor] = None
        self._out = None                   # the cycle's output of t_{k-1}
        self._held = False
        self._cycle_rows: Dict[str, list] = {k: [] for k in CYCLE_SIGNALS}

    @property
    def done(self) -> bool:
        return self.cycle.done

    @property
    def cut(self) -> bool:
        """The scenario's duration ran out before the cycle was done."""
        return not self.cycle.done and self.loop.k >= self.loop.n_steps

    def step(self) -> None:
        loop, out = self.loop, self._out
        enabled = out is not None and out.enable
        if not enabled:
            if not self._held:             # the hold starts: the nodes reset their maths
                loop.manipulator.reset()
                loop.platform.reset()
                self._held = True
            for r in loop.ramps:
                r.stop()                   # enabling starts from rest
        else:
            self._held = False
            loop.manipulator.set_reference_speed(out.v_r)
        loop.enabled = enabled
        t = loop.t
        row = loop.step()
        frame = loop.last_frame
        if self.monitor is None:           # the seam-end rule knows the distance from the start to the end
            seam = loop.seam
            self.monitor = CycleMonitor(MonitorConfig(seam_length=seam.length - loop.sensors.last_contact.s))
            self.cycle.start(t)
        m = self.monitor
        m.tracking_error(t, row['e1'], row['e2'], row['e3'], bool(row['e_valid']))
        m.touch_raw(t, frame.touch.reading)
        m.joint_states(t, frame.joints.angles if frame.joints.in_range else (float('nan'),) * 3)
        m.wheel_encoders(t)
        m.command('arm', t, bool(loop._arm_safe_prev))
        m.command('platform', t, bool(loop._platform_own_safe_prev))
        m.motion(t, row['v_P_est'])
        st = self.power.state(t)
        m.weld_state(t, True, False, st.arc_established)
        m.reference_distance = self.cycle.s_ref
        out = self.cycle.step(m.inputs(t))
        self.power.set_outputs(out.gas_on, out.arc_on, t)
        st = self.power.state(t)           # the row holds the board under the command of t_k, as the sim's
        self._out = out
        c = self._cycle_rows
        c['v_r'].append(out.v_r)
        c['cycle_enable'].append(out.enable)
        c['phase_index'].append(PHASES.index(out.phase))
        c['gas_on'].append(st.gas_on)
        c['arc_on'].append(st.arc_on)
        c['arc_established'].append(st.arc_established)

    def run(self) -> Dict[str, np.ndarray]:
        """Step until the cycle is done or the duration is over; the series with the cycle's signals."""
        while not self.cycle.done and self.loop.k < self.loop.n_steps:
            self.step()
        return self.series()

    def series(self) -> Dict[str, np.ndarray]:
        s = self.loop.recorder.arrays()
        for k, v in self._cycle_rows.items():
            s[k] = np.asarray(v, dtype=bool if k in CYCLE_BOOL else float)
        return s

    def result(self) -> Optional[dict]:
        """The Weld action's result as make sim's operator keeps it; None while not done (a cut run)."""
        if not self.cycle.done:
            return None
        r = self.cycle.result()
        return {'outcome': OUTCOME_NAMES.get(r.outcome, str(r.outcome)), 'reason': r.reason,
                'distance': float(r.distance), 'duration': float(r.duration), 'e2_rms': float(r.e2_rms)}


def run_weld(scenario: Scenario, speed: float = 0.0, length: float = 0.0, schedule: str = ''
             ) -> Tuple[Dict[str, np.ndarray], Optional[dict], bool]:
    """(series, the action's result or None, cut by the duration) of one weld in-process."""
    w = WeldLoop(scenario, speed, length, schedule)
    series = w.run()
    return series, w.result(), w.cut


__all__ = ['WeldLoop', 'run_weld']
