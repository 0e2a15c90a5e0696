"""In-process closed loop without ROS: plant + sensors + the drivers' conversions + both controllers.

Per control step k (t_k = k T, T = 1 / control_rate_hz) it does what the lockstep graph does
(doc/ARCHITECTURE.md, "Lockstep protocol"), with the same one-step feedback delay:

1. sample every sensor at t_k (touch-sensor ADC -> ``wmm_drivers.conversions`` -> E_T by Eq. 48,
   joint encoder counts -> angles + rates, accumulated wheel ticks);
2. platform controller: the encoder ticks feed ``PlatformMotionEstimator`` (v_P, w_P)_k; the sliding
   mode uses the measured joint angles, the arm's command theta'_{k-1} (Fig. 8 feedback; zero at
   k = 0) and (v_P, w_P)_k -> tau_k; it publishes (v_P, w_P)_k as feedback;
3. manipulator controller: E_T_k, joint angles_k and the platform feedback (v_P, w_P)_{k-1} (rest at
   k = 0) -> theta'_k;
4. the plant integrates [t_k, t_k+1) with (tau_k, theta'_k) held.
An invalid touch reading (no contact / out of range) or joint reading, or a controller refusing its
input, gives the safe zero command of that controller (as the nodes do) and ``safe_stop``. As the
nodes do (doc/ARCHITECTURE.md, "Safety contract"), each controller also stops while the other's output
of t_{k-1} was a safe stop (the platform follows the arm; the arm follows the platform's own faults).
The nodes' fault latch and resume ramp are not modelled: the loop resumes when the input is good.
``enabled`` False holds the machine as a disabled weld cycle does (``require_cycle``: zero commands,
no safe stop, the estimator still running); ``ramps`` (two ``wmm_control.resume.ResumeRamp``, platform
and arm) scale the commands after it as the nodes do (``wmm_sim.weld_loop``).

``run(scenario) -> series`` (dict of numpy arrays, names and units in :mod:`wmm_sim.series`); the
row at t_k holds the inputs the controllers saw at t_k, their outputs, and the true state at t_k
(torch velocities with the joint rates held over [t_k, t_k+1)).
"""
from __future__ import annotations

import math
import time
from typing import Dict, Optional, Tuple

import numpy as np

from wmm_control import kinematics
from wmm_control.errors import platform_error
from wmm_control.estimation import PlatformMotionEstimator
from wmm_control.manipulator_controller import ManipulatorController
from wmm_control.sliding_mode import PlatformController
from wmm_drivers import conversions as conv

from .metrics import compute_metrics
from .plant import Plant, PlantConfig
from .scenario import Scenario, initial_state
from .seams import make_seam
from .sensors import SensorConfig, SensorSuite, touch_calibration
from .series import SeriesRecorder

ZERO3 = (0.0, 0.0, 0.0)


# The simulated robot's motor boards brake on a zero torque command (PlantConfig.zero_torque_brake_s):
# without it the frictionless plant coasts on at the speed it had when a controller stopped (an e-stop
# in travel: the platform drifted until the touch sensor lost the seam while the lockstep sim stepped
# idle). It acts only on an exactly zero command, so no weld's controlled motion changes.
ZERO_TORQUE_BRAKE_S = 0.05


def build_plant(sc: Scenario) -> Plant:
    """The plant of a scenario (robot = the profile's geometry/inertia, Table 1), at its IC."""
    prof = sc.control_profile
    cfg = PlantConfig(geometry=prof.geometry, inertia=prof.inertia, physics_rate_hz=sc.physics_rate_hz,
                      servo=sc.servo, disturbance=sc.disturbance_spec(), zero_torque_brake_s=ZERO_TORQUE_BRAKE_S)
    return Plant(cfg, initial_state(sc, make_seam(sc.seam)))


def build_sensors(sc: Scenario) -> SensorSuite:
    """Sensors calibrated for the scenario's roller radius; noise seeded by the scenario seed."""
    prof = sc.control_profile
    enc = conv.EncoderCalibration(wheel_radius=prof.geometry.r, half_track=prof.geometry.b)
    return SensorSuite(make_seam(sc.seam), touch_calibration(sc.roller_radius), conv.JointSensorCalibration(),
                       enc, SensorConfig(mode=sc.sensors, seed=sc.seed))


def make_estimator(prof) -> PlatformMotionEstimator:
    """The platform controller's encoder estimator, configured from the profile as the node does
    (``from_profile`` when wmm_control offers it; otherwise the profile's estimation fields)."""
    factory = getattr(PlatformMotionEstimator, 'from_profile', None)
    if factory is not None:
        return factory(prof)
    est = prof.estimation
    kwargs = {'window_s': est.window_s}
    if hasattr(est, 'bandwidth'):
        kwargs['bandwidth'] = est.bandwidth
        kwargs['inertia'] = prof.inertia
    return PlatformMotionEstimator(prof.geometry, **kwargs)


class ClosedLoop:
    """One scenario's closed loop; :meth:`step` advances one control period, :meth:`run` to the end."""

    def __init__(self, scenario: Scenario, plant: Optional[Plant] = None,
                 sensors: Optional[SensorSuite] = None):
        self.scenario = sc = scenario
        self.profile = prof = sc.control_profile
        self.seam = make_seam(sc.seam)
        self.plant = plant or build_plant(sc)
        self.sensors = sensors or build_sensors(sc)
        self.sensors.estimate_joint_rates = False   # the controllers use theta'_cmd, not the estimate
        self.manipulator = ManipulatorController(prof)
        self.platform = PlatformController(prof)
        self.estimator = make_estimator(prof)
        self._estimator_takes_torque = hasattr(self.estimator, 'set_torque')
        self.period = 1.0 / sc.control_rate_hz
        self.n_steps = int(round(sc.duration_s * sc.control_rate_hz))
        self.k = 0
        self.recorder = SeriesRecorder()
        # feedback held from the previous step (lockstep: each controller sees the other's t_{k-1})
        self._arm_cmd_prev: Optional[Tuple[float, float, float]] = None
        self._motion_prev: Optional[Tuple[float, float]] = None
        self._arm_safe_prev = False           # the arm's command of t_{k-1} was a safe stop
        self._platform_own_safe_prev = False  # the platform's t_{k-1} was a safe stop of its own
        self.faults: Dict[str, int] = {}
        self.enabled = True                   # False: held still (a disabled weld cycle), not a fault
        self.ramps = None                     # (platform, arm) ResumeRamp after a hold, as the nodes

    @property
    def t(self) -> float:
        return self.k * self.period

    def _fault(self, msg: str) -> None:
        self.faults[msg] = self.faults.get(msg, 0) + 1

    def step(self, apply: bool = True) -> dict:
        """Sample, control, record the row of t_k, then (``apply``) integrate to t_{k+1}."""
        plant, g, dt = self.plant, self.profile.geometry, self.period
        t = self.t
        torch = plant.torch_pose()
        frame = self.sensors.sample(t, torch, plant.theta, plant.theta_dot, plant.wheel_angles)
        truth = self.sensors.last_contact
        self.last_frame = frame
        js = frame.joints
        safe = False

        # --- platform controller (estimator every step, as the node does) ---
        enc = frame.encoders
        try:
            v_est, w_est = self.estimator.update(enc.right_ticks, enc.left_ticks, enc.ticks_per_rev, t)
        except ValueError as exc:
            self._fault(f'estimator: {exc}')
            v_est = w_est = 0.0
        pc = None
        idle = not self.enabled
        following = self._arm_safe_prev and not idle
        if idle:
            pass
        elif following:
            self._fault('platform controller: following the arm\'s safe_stop')
        elif frame.touch.valid and js.in_range:
            td_fb = self._arm_cmd_prev or ZERO3
            try:
                pc = self.platform.step(js.angles, td_fb, v_est, w_est, dt)
            except ValueError as exc:
                self._fault(f'platform controller: {exc}')
        else:
            self._fault('platform controller: ' + (frame.touch.reading.reason or js.reason))
        tau = (pc.tau_rw, pc.tau_lw) if pc is not None else (0.0, 0.0)
        if self.ramps is not None and pc is not None:
            tau = self.ramps[0].apply(tau, dt)
        safe |= pc is None and not idle
        if self._estimator_takes_torque:
            self.estimator.set_torque(*tau)      # the torques held until the next sample

        # --- manipulator controller (platform feedback from t_{k-1}) ---
        mc = None
        if idle:
            pass
        elif self._platform_own_safe_prev:
            self._fault('manipulator controller: following the platform\'s safe_stop')
        elif frame.touch.valid and js.in_range:
            v_fb, w_fb = self._motion_prev or (0.0, 0.0)
            try:
                mc = self.manipulator.step(frame.touch.e, js.angles, v_fb, w_fb, dt)
            except ValueError as exc:
                self._fault(f'manipulator controller: {exc}')
        else:
            self._fault('manipulator controller: ' + (frame.touch.reading.reason or js.reason))
        rates = tuple(mc.theta_dot) if mc is not None else ZERO3
        if self.ramps is not None and mc is not None:
            rates = self.ramps[1].apply(rates, dt)
        safe |= mc is None and not idle
        self._arm_cmd_prev = rates
        self._motion_prev = (v_est, w_est)
        self._arm_safe_prev = mc is None and not idle
        self._platform_own_safe_prev = pc is None and not following and not idle

        # --- record t_k ---
        pose = plant.platform_pose
        v, w = plant.platform_velocity()
        cfg = plant.config
        h1, h2, h3 = rates if cfg.servo == 'ideal' else plant.theta_dot
        mr = cfg.max_joint_rate
        held = (max(-mr, min(mr, h1)), max(-mr, min(mr, h2)), max(-mr, min(mr, h3)))
        vx, vy, w_E = kinematics.torch_world_velocity(pose, v, w, plant.theta, held, g)
        th_R = truth.ref_pose[2]
        v_E = vx * math.cos(th_R) + vy * math.sin(th_R)
        e_mb = (pc.e4, pc.e5, pc.e6) if pc is not None else platform_error(js.angles, g)
        th = plant.theta
        m_lim = cfg.max_wheel_torque
        te = frame.touch.e
        ws = plant.wheel_speeds
        ref = truth.ref_pose
        row = {
            't': t, 'e1': te[0], 'e2': te[1], 'e3': te[2],
            'e_valid': frame.touch.valid,
            'e1_true': truth.e1, 'e2_true': truth.e2, 'e3_true': truth.e3, 'in_contact': truth.in_contact,
            'e4': e_mb[0], 'e5': e_mb[1], 'e6': e_mb[2],
            'e4_dot': pc.e4_dot if pc else 0.0, 'e5_dot': pc.e5_dot if pc else 0.0,
            'e6_dot': pc.e6_dot if pc else 0.0,
            's1': pc.s1 if pc else 0.0, 's2': pc.s2 if pc else 0.0, 'psi': float(pc.psi) if pc else 0.0,
            'th1': th[0], 'th2': th[1], 'th3': th[2],
            'th1_dot': rates[0], 'th2_dot': rates[1], 'th3_dot': rates[2],
            'v_P': v, 'w_P': w, 'v_P_est': v_est, 'w_P_est': w_est,
            'X_P': pose[0], 'Y_P': pose[1], 'Phi_P': pose[2],
            'w_rw': ws[0], 'w_lw': ws[1],
            'tau_rw': tau[0], 'tau_lw': tau[1],
            'v_E': v_E, 'w_E': w_E, 'X_E': torch[0], 'Y_E': torch[1], 'Phi_E': torch[2],
            'X_R': ref[0], 'Y_R': ref[1], 's_R': truth.s,
            'arm_saturated': bool(mc.saturated) if mc else False,
            'near_singular': bool(mc.near_singular) if mc else False,
            'wheel_saturated': bool(pc is not None and pc.saturated) or abs(tau[0]) > m_lim
            or abs(tau[1]) > m_lim,
            'safe_stop': safe,
        }
        self.recorder.append(row)
        if apply:
            plant.step_for(dt, tau, rates)
        self.k += 1
        return row

    def run(self) -> Dict[str, np.ndarray]:
        """Run to the scenario's duration (rows t_0 .. t_N, N = duration * rate) and return the series."""
        while self.k < self.n_steps:
            self.step()
        self.step(apply=False)          # the final row at t_N (commands computed, not applied)
        return self.recorder.arrays()


def run(scenario: Scenario) -> Dict[str, np.ndarray]:
    """Simulate ``scenario`` in-process; the series of :mod:`wmm_sim.series`."""
    return ClosedLoop(scenario).run()


def run_with_metrics(scenario: Scenario):
    """(series, metrics) with wall_time_s and real_time_factor added to the metrics."""
    t0 = time.perf_counter()
    series = run(scenario)
    wall = time.perf_counter() - t0
    m = compute_metrics(series, scenario)
    m['wall_time_s'] = wall
    m['real_time_factor'] = m['sim_time_s'] / wall if wall > 0 else float('inf')
    return series, m


__all__ = ['ClosedLoop', 'run', 'run_with_metrics', 'build_plant', 'build_sensors', 'make_estimator']
