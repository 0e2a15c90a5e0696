"""Simulation scenarios: seam, duration, profile, initial conditions, sensors, disturbance (ROS-free).

Initial conditions (paper Table 2 and Sec. 5.2; ERRATA):
- ``table2``: e1 = 4 mm, e2 = 6 mm, e3 = -15 deg; e4 = e5 = e6 = 0 (arm at the good posture);
- ``text``:   e1 = 6 mm, e2 = 4 mm, e3 = -15 deg (Sec. 5.2's reading); e4 = e5 = e6 = 0.
The touch sensor ties e1 to e3 (Eq. 48: e1 = -r_r sin e3), so each IC fixes the calibrated roller
radius r_r = -e1 / sin e3 (15.45 mm resp. 23.18 mm). The robot starts at rest (eta = 0).

Construction of the initial state: R = seam(s_start) with Phi_R = tangent angle; the torch pose
follows from Eq. 18 inverted, Phi_E = Phi_R - e3, E = R - Rot(Phi_E) (e1, e2); the platform from the
arm at the good posture (torch at (0, D) in the platform frame, Phi_E = Phi_P).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Optional, Tuple

from wmm_control.params import GOOD_POSTURE, PROFILES, ControlProfile, load_profile

from .plant import DISTURBANCE_KINDS, Disturbance, PlantState
from .seams import SEAMS, Seam, make_seam
from .sensors import SENSOR_MODES

MM = 1e-3
DEG = math.pi / 180.0

# (e1 [m], e2 [m], e3 [rad])
INITIAL_CONDITIONS: Dict[str, Tuple[float, float, float]] = {
    'table2': (4.0 * MM, 6.0 * MM, -15.0 * DEG),
    'text': (6.0 * MM, 4.0 * MM, -15.0 * DEG),
}

CONTROL_RATE_RANGE = (50.0, 1000.0)      # [Hz], as the controller nodes accept
DURATION_RANGE = (0.1, 3600.0)           # [s]

# default disturbance amplitudes per kind: (f_v [m/s^2], f_w [rad/s^2]), within the production
# profile's gamma (15 mm/s^2, 20 deg/s^2)
DEFAULT_DISTURBANCE_AMPLITUDE = (0.005, 0.05)


@dataclass(frozen=True)
class Scenario:
    """One simulation run (validated on construction; errors list the valid values)."""

    seam: str = 'straight_arc_1m'
    duration_s: float = 60.0
    profile: str = 'production'
    ic: str = 'table2'
    control_rate_hz: float = 100.0
    sensors: str = 'quantised'
    disturbance: str = 'none'
    seed: int = 0
    physics_rate_hz: float = 1000.0
    servo: str = 'ideal'
    disturbance_amplitude: Tuple[float, float] = DEFAULT_DISTURBANCE_AMPLITUDE

    def __post_init__(self):
        amp = self.disturbance_amplitude
        if isinstance(amp, (list, tuple)):     # JSON/CLI give lists: keep the dataclass hashable
            object.__setattr__(self, 'disturbance_amplitude', tuple(amp))
        validate_scenario(self)

    @property
    def control_profile(self) -> ControlProfile:
        return load_profile(self.profile)

    @property
    def initial_error(self) -> Tuple[float, float, float]:
        return INITIAL_CONDITIONS[self.ic]

    @property
    def roller_radius(self) -> float:
        """r_r = -e1 / sin e3 of the chosen IC (Eq. 48)."""
        e1, _, e3 = self.initial_error
        return -e1 / math.sin(e3)

    @property
    def name(self) -> str:
        return (f'{self.seam}-{self.profile}-{self.ic}-{self.control_rate_hz:g}Hz-{self.sensors}'
                f'-{self.disturbance}-seed{self.seed}')

    def disturbance_spec(self) -> Disturbance:
        return Disturbance(kind=self.disturbance, amplitude=tuple(self.disturbance_amplitude),
                           seed=self.seed)

    def to_dict(self) -> dict:
        return {'seam': self.seam, 'duration_s': self.duration_s, 'profile': self.profile, 'ic': self.ic,
                'control_rate_hz': self.control_rate_hz, 'sensors': self.sensors,
                'disturbance': self.disturbance, 'seed': self.seed,
                'physics_rate_hz': self.physics_rate_hz, 'servo': self.servo,
                'disturbance_amplitude': list(self.disturbance_amplitude)}


def _choice(name: str, value, valid) -> None:
    if value not in valid:
        raise ValueError(f'{name} = {value!r} is not valid; valid values: {", ".join(sorted(valid))}')


def _number(name: str, value, lo: float, hi: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not lo <= value <= hi:
        raise ValueError(f'{name} = {value!r} must be a number in [{lo:g}, {hi:g}]')


def validate_scenario(sc: Scenario) -> None:
    """ValueError naming the field and listing the valid values/range."""
    _choice('seam', sc.seam, SEAMS)
    _choice('profile', sc.profile, PROFILES)
    _choice('ic', sc.ic, INITIAL_CONDITIONS)
    _choice('sensors', sc.sensors, SENSOR_MODES)
    _choice('disturbance', sc.disturbance, DISTURBANCE_KINDS)
    _choice('servo', sc.servo, ('ideal', 'lag'))
    _number('duration_s', sc.duration_s, *DURATION_RANGE)
    _number('control_rate_hz', sc.control_rate_hz, *CONTROL_RATE_RANGE)
    _number('physics_rate_hz', sc.physics_rate_hz, 1000.0, 20000.0)
    if isinstance(sc.seed, bool) or not isinstance(sc.seed, int) or sc.seed < 0:
        raise ValueError(f'seed = {sc.seed!r} must be a non-negative integer')
    if sc.physics_rate_hz < sc.control_rate_hz:
        raise ValueError(f'physics_rate_hz ({sc.physics_rate_hz:g}) must be >= control_rate_hz '
                         f'({sc.control_rate_hz:g})')
    ratio = sc.physics_rate_hz / sc.control_rate_hz
    if abs(ratio - round(ratio)) > 1e-9:
        raise ValueError(f'physics_rate_hz / control_rate_hz = {ratio:g} must be an integer '
                         f'(the control period is a whole number of physics steps)')
    amp = sc.disturbance_amplitude
    if len(amp) != 2 or not all(isinstance(a, (int, float)) and math.isfinite(a) and a >= 0 for a in amp):
        raise ValueError(f'disturbance_amplitude = {amp!r} must be two finite numbers >= 0 '
                         f'(f_v [m/s^2], f_w [rad/s^2])')


def scenario_from_dict(d) -> Scenario:
    """A :class:`Scenario` from a mapping (JSON, CLI); unknown keys are refused listing the fields."""
    import dataclasses
    if not hasattr(d, 'keys'):
        raise ValueError(f'a scenario must be a mapping of fields, got {type(d).__name__}')
    names = [f.name for f in dataclasses.fields(Scenario)]
    unknown = sorted(set(d) - set(names))
    if unknown:
        raise ValueError(f'unknown scenario field(s) {unknown}; valid fields: {", ".join(names)}')
    return Scenario(**dict(d))


def initial_state(sc: Scenario, seam: Optional[Seam] = None) -> PlantState:
    """Plant state at t = 0 that realises the scenario's E_T (e4 = e5 = e6 = 0, at rest)."""
    seam = seam or make_seam(sc.seam)
    g = sc.control_profile.geometry
    e1, e2, e3 = sc.initial_error
    XR, YR, PhiR = seam.reference_pose(seam.s_start)
    PhiE = PhiR - e3
    c, s = math.cos(PhiE), math.sin(PhiE)
    XE = XR - (c * e1 - s * e2)
    YE = YR - (s * e1 + c * e2)
    PhiP = PhiE                       # good posture: th1 + th2 + th3 - pi/2 = 0
    xM, D = getattr(g, 'x_M', 0.0), g.D   # good-posture torch tip (x_M, D) in the platform frame
    c, s = math.cos(PhiP), math.sin(PhiP)
    XP = XE - (c * xM - s * D)             # E = P + Rot(PhiP) (x_M, D)
    YP = YE - (s * xM + c * D)
    return PlantState(t=0.0, X=XP, Y=YP, Phi=PhiP, theta=GOOD_POSTURE, theta_dot=(0.0, 0.0, 0.0))


__all__ = ['Scenario', 'INITIAL_CONDITIONS', 'validate_scenario', 'initial_state', 'scenario_from_dict',
           'CONTROL_RATE_RANGE', 'DURATION_RANGE']
