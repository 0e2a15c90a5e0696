"""The simulation node's ROS-free core: one scenario's plant + sensors, stepped by external commands.

The sim node (``wmm_sim.nodes.sim_node``) is thin glue over :class:`SimCore`: per control step k
(t_k = k T, T = 1 / control_rate_hz) it

1. :meth:`SimCore.sample` -> :class:`Sample`: every sensor at t_k exactly as the boards produce it
   (touch-sensor ADC counts, joint encoder counts, accumulated wheel ticks; ``wmm_sim.sensors``),
   turned into the published values by the drivers' own conversions (``wmm_drivers.conversions``:
   Eq. 48 for E_T, the joint-rate estimator, the encoder odometry of Eq. 2-7), plus the ground truth;
2. (the controllers answer with theta'_k, tau_k over ROS);
3. :meth:`SimCore.apply` records the row of t_k (``wmm_sim.series`` names, the same row as
   ``wmm_sim.closed_loop`` records) and integrates [t_k, t_k+1) with the commands held.

The row's controller-internal signals (s1, s2, psi, e4'..e6', v_P_est, w_P_est) are not on the
commands: the node passes them in later with :meth:`SimCore.add_platform_error` /
:meth:`SimCore.add_platform_motion` (keyed by stamp); :meth:`SimCore.series` merges them (NaN where
a message never arrived, zeros for a safe-stop step, as the in-process loop records).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, NamedTuple, Optional, Tuple

import numpy as np

from wmm_control import kinematics
from wmm_control.errors import platform_error
from wmm_drivers import conversions as conv
from wmm_drivers.arc_interlock import ArcInterlock, InterlockConfig

from .closed_loop import build_plant, build_sensors
from .power_source import DistanceTrigger, PowerSource, PowerSourceConfig, board_bits
from .scenario import Scenario
from .seams import make_seam
from .sensors import SensorFrame
from .series import SIGNALS, SeriesRecorder

NS = 1_000_000_000
ZERO3 = (0.0, 0.0, 0.0)


def stamp_ns(k: int, rate_hz: float) -> int:
    """t_k in integer nanoseconds (no float drift over a long weld: k / rate, rounded once)."""
    return int(round(k * NS / rate_hz))


class Sample(NamedTuple):
    """Everything published at t_k (values already through the drivers' conversions)."""

    k: int
    t_ns: int
    frame: SensorFrame                       # the boards' readings (touch, joints, encoders)
    touch_e: Tuple[float, float, float]      # E_T by Eq. 48 (zeros when not valid)
    touch_valid: bool
    odom_pose: conv.Pose2D                   # encoder odometry (base driver's integrator)
    odom_twist: conv.Twist2D
    ticks: Tuple[int, int]                   # accumulated wheel ticks as the base board sends them
    true_pose: Tuple[float, float, float]    # (X_P, Y_P, Phi_P)
    true_twist: Tuple[float, float]          # (v_P, w_P)
    torch_pose: Tuple[float, float, float]   # (X_E, Y_E, Phi_E)
    ref_pose: Tuple[float, float, float]     # reference point R (X_R, Y_R, Phi_R)
    true_e: Tuple[float, float, float]       # true E_T (Eq. 18 w.r.t. R)
    in_contact: bool


@dataclass
class Command:
    """The controllers' answer for one stamp (from the two command messages)."""

    theta_dot: Tuple[float, float, float] = ZERO3
    tau: Tuple[float, float] = (0.0, 0.0)
    arm_saturated: bool = False
    near_singular: bool = False
    arm_safe_stop: bool = False
    wheel_saturated: bool = False
    base_safe_stop: bool = False


_LATE_FIELDS = ('e4_dot', 'e5_dot', 'e6_dot', 's1', 's2', 'psi', 'v_P_est', 'w_P_est')


class SimCore:
    """Plant + sensors of one :class:`~wmm_sim.scenario.Scenario`, advanced one control period per
    :meth:`apply`. ``n_steps`` = duration x rate; rows t_0 .. t_N (the last one is recorded by
    :meth:`finish` without integrating), as ``closed_loop.run`` does."""

    def __init__(self, scenario: Scenario, record: bool = True):
        self.scenario = sc = scenario
        self.profile = sc.control_profile
        self.geometry = self.profile.geometry
        self.seam = make_seam(sc.seam)
        self.plant = build_plant(sc)
        self.sensors = build_sensors(sc)          # joint rates estimated as the joint driver does
        self.touch_cal = self.sensors.touch_cal
        self.enc_cal = self.sensors.enc_cal
        self.odometry = conv.OdometryIntegrator(self.enc_cal)   # the base driver's, from pose 0
        self.period = 1.0 / sc.control_rate_hz
        self.n_steps = int(round(sc.duration_s * sc.control_rate_hz))
        self.k = 0
        self.record = record
        self.recorder = SeriesRecorder()
        self._late: Dict[int, Dict[str, float]] = {}
        self._row_stamps: List[int] = []
        self._safe_rows: List[bool] = []
        self.current: Optional[Sample] = None
        self.input_faults = 0
        self.last_input_fault = ''

    # ------------------------------------------------------------------ stepping
    @property
    def done(self) -> bool:
        """True once the row of t_N has been recorded."""
        return self.k > self.n_steps

    @property
    def t_ns(self) -> int:
        return stamp_ns(self.k, self.scenario.control_rate_hz)

    def sample(self) -> Sample:
        """Sample every sensor at t_k (call once per k, before :meth:`apply`)."""
        p = self.plant
        t_ns = self.t_ns
        t = t_ns / NS
        torch = p.torch_pose()
        frame = self.sensors.sample(t, torch, p.theta, p.theta_dot, p.wheel_angles)
        truth = self.sensors.last_contact
        enc = frame.encoders
        # the base board sends whole ticks (ideal mode's fractional ticks are floored as a board would)
        ticks = (int(math.floor(enc.right_ticks)), int(math.floor(enc.left_ticks)))
        pose, twist = self.odometry.update(ticks[0], ticks[1], frame.t)
        s = Sample(self.k, t_ns, frame, frame.touch.e, frame.touch.valid, pose, twist, ticks,
                   p.platform_pose, tuple(p.platform_velocity()), torch, truth.ref_pose,
                   (truth.e1, truth.e2, truth.e3), truth.in_contact)
        self.current = s
        return s

    def apply(self, cmd: Command) -> None:
        """Record the row of t_k with ``cmd`` and integrate one control period (k -> k+1)."""
        s = self.current
        if s is None or s.k != self.k:
            raise RuntimeError(f'apply() for step {self.k} without sample()')
        if self.record:
            self._record(s, cmd)
        if self.k < self.n_steps:
            self.plant.step_for(self.period, cmd.tau, cmd.theta_dot)
            if self.plant.input_fault:
                self.input_faults += 1
                self.last_input_fault = self.plant.input_fault
        self.k += 1
        self.current = None

    # ------------------------------------------------------------------ series
    def add_platform_error(self, t_ns: int, e4_dot: float, e5_dot: float, e6_dot: float,
                           s1: float, s2: float, psi: float) -> None:
        d = self._late.setdefault(t_ns, {})
        d.update(e4_dot=e4_dot, e5_dot=e5_dot, e6_dot=e6_dot, s1=s1, s2=s2, psi=psi)

    def add_platform_motion(self, t_ns: int, v: float, w: float) -> None:
        self._late.setdefault(t_ns, {}).update(v_P_est=v, w_P_est=w)

    def _record(self, s: Sample, cmd: Command) -> None:
        p, g = self.plant, self.geometry
        fr = s.frame
        js = fr.joints
        th = p.theta
        # record what the plant applies: a non-finite command is applied as zero (Plant._inputs)
        rates = cmd.theta_dot if all(map(math.isfinite, cmd.theta_dot)) else ZERO3
        tau = cmd.tau if all(map(math.isfinite, cmd.tau)) else (0.0, 0.0)
        held = rates if p.config.servo == 'ideal' else p.theta_dot
        mr = p.config.max_joint_rate
        held = tuple(max(-mr, min(mr, x)) for x in held)
        v, w = s.true_twist
        vx, vy, w_E = kinematics.torch_world_velocity(s.true_pose, v, w, th, held, g)
        th_R = s.ref_pose[2]
        e_mb = platform_error(js.angles, g)
        m_lim = p.config.max_wheel_torque
        safe = cmd.arm_safe_stop or cmd.base_safe_stop
        nan = float('nan')
        row = {
            't': s.t_ns / NS, 'e1': s.touch_e[0], 'e2': s.touch_e[1], 'e3': s.touch_e[2],
            'e_valid': s.touch_valid,
            'e1_true': s.true_e[0], 'e2_true': s.true_e[1], 'e3_true': s.true_e[2],
            'in_contact': s.in_contact,
            'e4': e_mb[0], 'e5': e_mb[1], 'e6': e_mb[2],
            'e4_dot': nan, 'e5_dot': nan, 'e6_dot': nan, 's1': nan, 's2': nan, 'psi': nan,
            'th1': th[0], 'th2': th[1], 'th3': th[2],
            'th1_dot': rates[0], 'th2_dot': rates[1], 'th3_dot': rates[2],
            'v_P': v, 'w_P': w, 'v_P_est': nan, 'w_P_est': nan,
            'X_P': s.true_pose[0], 'Y_P': s.true_pose[1], 'Phi_P': s.true_pose[2],
            'w_rw': p.wheel_speeds[0], 'w_lw': p.wheel_speeds[1],
            'tau_rw': tau[0], 'tau_lw': tau[1],
            'v_E': vx * math.cos(th_R) + vy * math.sin(th_R), 'w_E': w_E,
            'X_E': s.torch_pose[0], 'Y_E': s.torch_pose[1], 'Phi_E': s.torch_pose[2],
            # s_R: the truth at t_k (a delayed frame's contact is older)
            'X_R': s.ref_pose[0], 'Y_R': s.ref_pose[1], 's_R': self.sensors.last_contact.s,
            'arm_saturated': cmd.arm_saturated, 'near_singular': cmd.near_singular,
            'wheel_saturated': cmd.wheel_saturated or abs(tau[0]) > m_lim or abs(tau[1]) > m_lim,
            'safe_stop': safe,
        }
        self.recorder.append(row)
        self._row_stamps.append(s.t_ns)
        self._safe_rows.append(cmd.base_safe_stop)

    def missing_late(self) -> bool:
        """True while the last recorded row (not a safe stop) still waits for its controller signals."""
        if not self.record or not self._row_stamps or self._safe_rows[-1]:
            return False
        late = self._late.get(self._row_stamps[-1], {})
        return any(k not in late for k in _LATE_FIELDS)

    def series(self) -> Dict[str, np.ndarray]:
        """The recorded rows as ``wmm_sim.series`` arrays, with the late controller signals merged."""
        out = self.recorder.arrays()
        for i, t_ns in enumerate(self._row_stamps):
            late = self._late.get(t_ns)
            if late is None and self._safe_rows[i]:
                late = dict.fromkeys(('e4_dot', 'e5_dot', 'e6_dot', 's1', 's2', 'psi'), 0.0)
            for k, v in (late or {}).items():
                out[k][i] = v
        return out


def _stamp_s(m) -> Optional[float]:
    """A message's header stamp [s] (None without one: duck-typed test objects)."""
    h = getattr(m, 'header', None)
    return None if h is None else h.stamp.sec + h.stamp.nanosec * 1e-9


class WeldIO:
    """The weld board of the non-HIL sim, ROS-free: the weld driver's policy and conversions around the
    power-source model, so the sim publishes what weld_driver would from the same power source.

    ``/wmm/weld/command``, ``/wmm/cycle``, both controllers' commands, the platform's motion and
    ``/wmm/estop`` go through ``arc_interlock.ArcInterlock`` (as in the driver: its streams timed on the
    caller's ``wall`` clock, sim time when the answers are in the lockstep step); the gated relays drive
    :class:`~wmm_sim.power_source.PowerSource` on sim time; :meth:`sample` reads the model as the board
    would (ADC counts, input/flag bits) and converts it with ``conversions.weld_reading_from_sample``.
    Everything is evaluated lazily from switching instants: a step that publishes nothing costs nothing.
    """

    def __init__(self, config: Optional[PowerSourceConfig] = None, cal: Optional[conv.WeldCalibration] = None,
                 timeout_s: float = 0.5, interlock: Optional[InterlockConfig] = None):
        self.power = PowerSource(config)
        self.cal = cal or conv.WeldCalibration()
        self.interlock = ArcInterlock(interlock or InterlockConfig(command_timeout_s=timeout_s))
        self.reason = 'no weld command yet'
        self.triggers: List[DistanceTrigger] = []     # faults armed at a distance (inject_at)

    def _drive(self, wall: float, t: float) -> None:
        out = self.interlock.outputs(wall)
        self.reason = out.reason
        self.power.set_outputs(out.gas_on, out.arc_on, t)

    def command(self, gas_on: bool, arc_on: bool, wall: float, t: float, stamp_s: Optional[float] = None,
                age_s: float = 0.0, current_setpoint: float = 0.0, voltage_setpoint: float = 0.0) -> str:
        """A weld command stamped ``stamp_s`` (default ``t``: in the step), ``age_s`` old on the sim's
        clock, with the procedure's setpoints; '' when taken, else the refusal."""
        why = self.interlock.command(gas_on, arc_on, t if stamp_s is None else stamp_s, age_s, wall)
        if not why:
            self.power.set_setpoints(*conv.weld_setpoints(current_setpoint, voltage_setpoint))
        self._drive(wall, t)
        return why

    def cycle(self, m, wall: float, t: float) -> None:
        """A ``CycleCommand`` (duck-typed)."""
        self.interlock.cycle(bool(m.enable), int(m.cycle_id), str(m.phase), wall,
                             float(getattr(m, 'post_flow_s', 0.0)), float(getattr(m, 'max_standstill_s', 0.0)),
                             stamp_s=_stamp_s(m))
        self._drive(wall, t)

    def step_inputs(self, t: float, phase: str, enable: bool, arm_safe_stop: bool = False,
                    platform_safe_stop: bool = False, v: float = 0.0, motion_valid: bool = True,
                    cycle_id: int = 1) -> None:
        """Every input of the arc interlock of one step at t (sim time), as the lockstep graph's topics bring
        them before the weld command of t: for in-process loops that drive the board without ROS."""
        self.interlock.cycle(enable, cycle_id, phase, t, stamp_s=t)
        self.interlock.controller('arm', arm_safe_stop, t)
        self.interlock.controller('platform', platform_safe_stop, t)
        self.interlock.motion(v, motion_valid, False, t)

    def controller(self, name: str, safe_stop: bool, wall: float, t: float, stamp_s: Optional[float] = None) -> None:
        self.interlock.controller(name, safe_stop, stamp_s)
        if safe_stop:
            self._drive(wall, t)

    def motion(self, v: float, valid: bool, safe_stop: bool, wall: float) -> None:
        self.interlock.motion(v, valid, safe_stop, wall)

    def estop(self, active: bool, wall: float, t: float) -> None:
        self.interlock.set_estop(active)
        self._drive(wall, t)

    def inject(self, fault: str, t: float, count: int = 1, after: float = 0.0) -> None:
        self.power.inject(fault, t, count=count, after=after)

    def inject_at(self, fault: str, at: float) -> None:
        """Arm ``fault`` to fire once the weld is ``at`` [m] along the seam from its first arc
        (:class:`~wmm_sim.power_source.DistanceTrigger`; the sim calls :meth:`seam_position`)."""
        self.triggers.append(DistanceTrigger(fault, at))

    def seam_position(self, s: float, t: float) -> None:
        """s_R [m] of the reference point at ``t``: fires the faults armed by :meth:`inject_at`."""
        if not self.triggers:
            return
        established = self.power.state(t).arc_established
        for trig in self.triggers:
            if trig.update(s, established):
                self.power.inject(trig.fault, t)

    def sample(self, wall: float, t: float) -> conv.WeldReading:
        self._drive(wall, t)
        st = self.power.state(t)
        outputs, inputs, flags = board_bits(st)
        ci, vi = conv.adc_from_weld(st.current, st.voltage, self.cal)
        return conv.weld_reading_from_sample(outputs, inputs, ci, vi, self.cal.adc_max, flags, self.cal)

    @property
    def blocked(self) -> bool:
        return bool(self.reason) and self.reason != 'no weld command yet' or self.interlock.estop


def command_from_messages(arm, base) -> Command:
    """:class:`Command` from a ``JointVelocityCommand`` and a ``WheelTorqueCommand`` (duck-typed:
    ROS-free tests pass simple objects)."""
    v = arm.velocity
    return Command(theta_dot=(float(v[0]), float(v[1]), float(v[2])),
                   tau=(float(base.right_torque), float(base.left_torque)),
                   arm_saturated=bool(arm.saturated), near_singular=bool(arm.near_singular),
                   arm_safe_stop=bool(arm.safe_stop), wheel_saturated=bool(base.saturated),
                   base_safe_stop=bool(base.safe_stop))


def save_series(path, series: Dict[str, np.ndarray]) -> None:
    """Write a series as ``.npz`` (one array per signal)."""
    np.savez(path, **series)


def load_series(path) -> Dict[str, np.ndarray]:
    """Read a series written by :func:`save_series`; ValueError naming missing signals."""
    with np.load(path) as z:
        out = {k: z[k] for k in z.files}
    missing = [k for k in SIGNALS if k not in out]
    if missing:
        raise ValueError(f'{path}: series lacks signals {missing}')
    return out


__all__ = ['SimCore', 'Sample', 'Command', 'WeldIO', 'command_from_messages', 'stamp_ns', 'save_series', 'load_series',
           'NS']
