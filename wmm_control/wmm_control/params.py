"""Parameters of the WMM controllers: geometry, inertia, gains, limits, and the two profiles.

One source of truth: every field carries metadata (description, unit, min, max); the ROS nodes declare
typed, range-checked parameters from :data:`PARAMETER_SPECS`, and ``config/paper.yaml`` /
``config/production.yaml`` are generated from :data:`PROFILES`::

    python -m wmm_control.params --write-config wmm_control/config

Everything is SI (m, rad, s, kg, N m). Table 1 of the paper gives gamma and Q in mm/s^2 and deg/s^2,
epsilon in deg; the ``paper`` profile reads *all* of the unit-less/odd Table 1 entries (k5, delta) in
the same mm/deg system and converts them here (see doc/derivation.md, "Unit reading of Table 1").
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Mapping

GOOD_POSTURE: tuple = (math.pi / 4, math.pi / 2, -math.pi / 4)   # (th1, th2, th3) [rad], Sec. 3.2

MM = 1e-3
DEG = math.pi / 180.0


def _f(default: float, description: str, unit: str, lo: float, hi: float):
    """A float dataclass field with the metadata the ROS layer declares parameters from."""
    return field(default=float(default),
                 metadata={'description': description, 'unit': unit, 'min': float(lo), 'max': float(hi)})


@dataclass(frozen=True)
class Geometry:
    """Kinematic dimensions (Table 1, Sec. 2.1/2.2)."""

    L1: float = _f(0.2, 'length of arm link 1', 'm', 0.01, 2.0)
    L2: float = _f(0.2, 'length of arm link 2', 'm', 0.01, 2.0)
    L3: float = _f(0.2, 'length of arm link 3 (to the torch tip E)', 'm', 0.01, 2.0)
    b: float = _f(0.105, 'half the distance between the driving wheels (2b = track)', 'm', 0.01, 2.0)
    r: float = _f(0.025, 'driving wheel radius', 'm', 0.001, 1.0)
    d: float = _f(0.01, 'distance from the wheel axle centre P to the mass centre', 'm', 0.0, 1.0)

    @property
    def D(self) -> float:
        """yE of the good posture (ERRATA Eq. 30): L1 sin(pi/4) + L2 sin(3pi/4) + L3 sin(pi/2).

        = L (1 + sqrt 2) = 0.48284 m for L1 = L2 = L3 = L = 0.2 m (cumulative angles, not Eq. 30's).
        """
        t1, t2, t3 = GOOD_POSTURE
        return (self.L1 * math.sin(t1) + self.L2 * math.sin(t1 + t2)
                + self.L3 * math.sin(t1 + t2 + t3))

    @property
    def x_M(self) -> float:
        """xE of the good posture: (L1 - L2)/sqrt 2, zero for equal links (the paper's robot).

        Eq. 30 puts M at (0, D); for unequal links we keep M at the good-posture tip so that
        E_mb = 0 exactly there (e4 = xE - x_M).
        """
        t1, t2, t3 = GOOD_POSTURE
        return (self.L1 * math.cos(t1) + self.L2 * math.cos(t1 + t2)
                + self.L3 * math.cos(t1 + t2 + t3))


@dataclass(frozen=True)
class Inertia:
    """Mass properties of the platform (Table 1, Eq. 10)."""

    m_c: float = _f(15.0, 'mass of the WMM without the driving wheels', 'kg', 0.01, 1000.0)
    m_w: float = _f(0.2, 'mass of one driving wheel with its motor', 'kg', 0.0, 100.0)
    I_c: float = _f(0.08, 'body inertia about the vertical axis through the mass centre', 'kg m^2',
                    1e-6, 100.0)
    I_w: float = _f(8e-5, 'wheel + motor inertia about the wheel axis', 'kg m^2', 1e-9, 10.0)
    I_m: float = _f(4e-5, 'wheel + motor inertia about a wheel diameter', 'kg m^2', 0.0, 10.0)


@dataclass(frozen=True)
class ManipulatorGains:
    """Kinematic controller of the arm (Eq. 24: E_T' = -K E_T) and the seam-rate estimate w_R_hat."""

    k1: float = _f(0.5, 'gain on e1 (along the torch heading)', '1/s', 1e-3, 100.0)
    k2: float = _f(0.7, 'gain on e2 (lateral)', '1/s', 1e-3, 100.0)
    k3: float = _f(0.5, 'gain on e3 (torch angle)', '1/s', 1e-3, 100.0)
    w_R_tau: float = _f(0.5, 'time constant of the low-pass on the seam-rate estimate '
                        'w_R_hat = e3\' + w_P + sum(th\'); 0 = do not estimate, use w_R_feedforward',
                        's', 0.0, 100.0)
    w_R_feedforward: float = _f(0.0, 'seam angular rate used when w_R_tau = 0 (straight seam: 0)',
                                'rad/s', -1.0, 1.0)


@dataclass(frozen=True)
class PlatformGains:
    """Sliding-mode controller of the platform (Eq. 34-35, 39 corrected, 46-47)."""

    k4: float = _f(2.0, 'sliding surface s1 = e4\' + k4 e4', '1/s', 1e-3, 1000.0)
    k5: float = _f(3.0 * DEG / MM, 'e5 coupling in s2 = e6\' + k6 e6 + k5 psi(e6) e5', 'rad/(m s)',
                   1e-3, 1e5)
    k6: float = _f(150.0, 'e6 gain in s2', '1/s', 1e-3, 1000.0)
    epsilon: float = _f(3.0 * DEG, 'psi hysteresis: on at |e6| <= eps, off at |e6| >= 2 eps (Eq. 35)',
                        'rad', 1e-4, 0.7)
    delta1: float = _f(0.1 * MM, 'boundary layer of s1 (Eq. 46-47)', 'm/s', 1e-7, 10.0)
    delta2: float = _f(0.1 * DEG, 'boundary layer of s2 (Eq. 46-47)', 'rad/s', 1e-7, 10.0)
    Q1: float = _f(5.0 * MM, 'reaching gain of s1', 'm/s^2', 0.0, 100.0)
    Q2: float = _f(8.0 * DEG, 'reaching gain of s2', 'rad/s^2', 0.0, 100.0)
    gamma1: float = _f(30.0 * MM, 'disturbance bound of the s1 channel (|f| <= gamma)', 'm/s^2',
                       0.0, 100.0)
    gamma2: float = _f(35.0 * DEG, 'disturbance bound of the s2 channel', 'rad/s^2', 0.0, 100.0)
    arm_feedback_lag: float = _f(2.0, 'control periods from the platform motion the arm\'s joint-rate '
                                 'feedback compensated to the platform step that uses it (lockstep: 2); '
                                 'E_mb\' is corrected to the platform\'s current motion (doc/derivation.md '
                                 '6.5); 0 = E_mb\' = J th\' as fed back', 'steps', 0.0, 10.0)


@dataclass(frozen=True)
class Limits:
    """Actuator limits and singularity handling."""

    max_joint_rate: float = _f(1.0, 'largest |th_i\'| commanded (uniform scaling above)', 'rad/s',
                               1e-3, 20.0)
    max_wheel_torque: float = _f(1.5, 'largest |tau| per wheel (uniform scaling above)', 'N m',
                                 1e-3, 100.0)
    singular_sin_theta2: float = _f(0.2, '|sin th2| below which damped least squares starts',
                                    '-', 1e-3, 0.99)
    dls_damping: float = _f(0.02, 'damping lambda of the least squares at th2 = 0 '
                            '(lambda^2 ramps from 0 at the threshold)', 'm', 1e-5, 1.0)
    max_seam_rate: float = _f(0.1, 'clamp on the estimated seam rate |w_R_hat|', 'rad/s', 0.0, 2.0)


@dataclass(frozen=True)
class Estimation:
    """Platform motion (v_P, w_P) from the wheel encoders (estimation.py)."""

    bandwidth: float = _f(4.0, 'pole of the model-based encoder observer (all three at -bandwidth); '
                          '0 = plain differencing over window_s', 'rad/s', 0.0, 100.0)
    window_s: float = _f(0.2, 'encoder differencing window when bandwidth = 0 '
                         '(error <= 1 count / window)', 's', 1e-3, 5.0)
    max_wheel_speed: float = _f(40.0, 'largest plausible wheel speed: a count change implying more '
                                '(board reset, reconnect) is refused, restarts the estimator and stops '
                                'the machine', 'rad/s', 0.1, 1000.0)


@dataclass(frozen=True)
class Safety:
    """Machine-state safety of both controllers (doc/ARCHITECTURE.md, "Safety contract")."""

    resume_ramp_s: float = _f(0.5, 'time of the jerk-bounded ramp (wmm_control.resume) from rest to the '
                              'control law\'s command after a safe stop is cleared', 's', 0.01, 30.0)
    joint_limit_margin: float = _f(0.05, 'soft limit = joint limit moved inward by this; toward a soft '
                                   'limit the arm command is cut (wmm_control.joint_limits), away is free',
                                   'rad', 0.0, 1.0)
    joint_1_min: float = _f(-3 * math.pi / 4, 'lower limit of th1 (good posture pi/4)', 'rad',
                            -2 * math.pi, 2 * math.pi)
    joint_1_max: float = _f(5 * math.pi / 4, 'upper limit of th1', 'rad', -2 * math.pi, 2 * math.pi)
    joint_2_min: float = _f(-math.pi / 2, 'lower limit of th2 (good posture pi/2)', 'rad',
                            -2 * math.pi, 2 * math.pi)
    joint_2_max: float = _f(3 * math.pi / 2, 'upper limit of th2', 'rad', -2 * math.pi, 2 * math.pi)
    joint_3_min: float = _f(-5 * math.pi / 4, 'lower limit of th3 (good posture -pi/4)', 'rad',
                            -2 * math.pi, 2 * math.pi)
    joint_3_max: float = _f(3 * math.pi / 4, 'upper limit of th3', 'rad', -2 * math.pi, 2 * math.pi)


_GROUPS = ('geometry', 'inertia', 'manipulator', 'platform', 'limits', 'estimation', 'safety')
_V_R_META = {'description': 'reference welding speed along the seam', 'unit': 'm/s',
             'min': 0.0, 'max': 0.1}


@dataclass(frozen=True)
class ControlProfile:
    """Everything both controllers need, in SI units."""

    name: str
    v_R: float = field(default=0.0075, metadata=_V_R_META)
    geometry: Geometry = field(default_factory=Geometry)
    inertia: Inertia = field(default_factory=Inertia)
    manipulator: ManipulatorGains = field(default_factory=ManipulatorGains)
    platform: PlatformGains = field(default_factory=PlatformGains)
    limits: Limits = field(default_factory=Limits)
    estimation: Estimation = field(default_factory=Estimation)
    safety: Safety = field(default_factory=Safety)


@dataclass(frozen=True)
class ParamSpec:
    """Declaration data of one flat ROS parameter (type double)."""

    name: str
    description: str
    unit: str
    min: float
    max: float
    default_paper: float
    default_production: float


# --- profiles --------------------------------------------------------------------------------------
# 'paper': Table 1 exactly, read in mm/deg (converted to SI above: the dataclass defaults ARE Table 1).
PAPER = ControlProfile(name='paper')

# 'production': tuned for 50 Hz..1 kHz control with encoder quantisation (doc/derivation.md, "Profiles").
PRODUCTION = ControlProfile(
    name='production',
    manipulator=ManipulatorGains(k1=2.0, k2=2.0, k3=2.0, w_R_tau=0.5),
    platform=PlatformGains(k4=1.0, k5=40.0, k6=2.0, epsilon=3.0 * DEG,
                           delta1=2.0 * MM, delta2=2.0 * DEG,
                           Q1=5.0 * MM, Q2=8.0 * DEG, gamma1=15.0 * MM, gamma2=20.0 * DEG,
                           arm_feedback_lag=0.0),
    limits=Limits(),
    estimation=Estimation(bandwidth=30.0, window_s=0.2),
)

PROFILES: Dict[str, ControlProfile] = {'paper': PAPER, 'production': PRODUCTION}


def load_profile(name: str) -> ControlProfile:
    """The named profile; ValueError listing the valid names."""
    try:
        return PROFILES[name]
    except (KeyError, TypeError):
        raise ValueError(f'unknown control profile {name!r}; valid: {", ".join(sorted(PROFILES))}') \
            from None


# --- flat parameter names --------------------------------------------------------------------------
def _flat_fields():
    """(flat name, group or None, field) for every numeric field, in declaration order."""
    out = [('v_R', None, next(f for f in dataclasses.fields(ControlProfile) if f.name == 'v_R'))]
    for g in _GROUPS:
        cls = type(getattr(PAPER, g))
        for f in dataclasses.fields(cls):
            out.append((f'{g}.{f.name}', g, f))
    return out


_FLAT = _flat_fields()


def profile_to_parameters(p: ControlProfile) -> Dict[str, float]:
    """Flat ROS parameter names -> values, e.g. {'v_R': 0.0075, 'geometry.L1': 0.2, ...}."""
    out = {}
    for flat, group, f in _FLAT:
        obj = p if group is None else getattr(p, group)
        out[flat] = float(getattr(obj, f.name))
    return out


def _check_value(flat: str, value) -> float:
    spec = PARAMETER_SPECS.get(flat)
    if spec is None:
        raise ValueError(f'unknown parameter {flat!r}; valid: {", ".join(PARAMETER_SPECS)}')
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{flat} = {value!r} must be a number [{spec.unit}]')
    v = float(value)
    if not math.isfinite(v) or v < spec.min or v > spec.max:
        raise ValueError(f'{flat} = {value!r} is out of range [{spec.min:g}, {spec.max:g}] '
                         f'{spec.unit} ({spec.description})')
    return v


def validate_profile(p: ControlProfile) -> None:
    """ValueError naming the field, its value and the allowed range if anything is off."""
    if not isinstance(p, ControlProfile):
        raise ValueError(f'not a ControlProfile: {p!r}')
    for flat, value in profile_to_parameters(p).items():
        _check_value(flat, value)
    lag = p.platform.arm_feedback_lag
    if lag != int(lag):
        raise ValueError(f'platform.arm_feedback_lag = {lag!r} must be a whole number of control periods')
    sf = p.safety
    for i in (1, 2, 3):
        lo, hi = getattr(sf, f'joint_{i}_min'), getattr(sf, f'joint_{i}_max')
        if not lo < hi:
            raise ValueError(f'safety.joint_{i}_min = {lo:g} must be below safety.joint_{i}_max = {hi:g} rad')
        if not lo + sf.joint_limit_margin < hi - sf.joint_limit_margin:
            raise ValueError(f'safety.joint_limit_margin = {sf.joint_limit_margin:g} rad leaves no range '
                             f'between the soft limits of joint_{i} ([{lo:g}, {hi:g}] rad)')


def profile_from_parameters(flat: Mapping[str, float], base: ControlProfile) -> ControlProfile:
    """``base`` with the flat values applied (any subset); validated. Unknown names are refused."""
    groups: Dict[str, dict] = {g: {} for g in _GROUPS}
    top = {}
    for name, value in flat.items():
        if name == 'profile':
            continue
        v = _check_value(name, value)
        if '.' in name:
            g, fname = name.split('.', 1)
            groups[g][fname] = v
        else:
            top[name] = v
    kwargs = dict(top)
    for g, changes in groups.items():
        if changes:
            kwargs[g] = dataclasses.replace(getattr(base, g), **changes)
    p = dataclasses.replace(base, **kwargs)
    validate_profile(p)
    return p


PARAMETER_SPECS: Dict[str, ParamSpec] = {}
for _flat, _group, _fld in _FLAT:
    _md = _fld.metadata
    PARAMETER_SPECS[_flat] = ParamSpec(
        name=_flat, description=_md['description'], unit=_md['unit'], min=_md['min'], max=_md['max'],
        default_paper=profile_to_parameters(PAPER)[_flat],
        default_production=profile_to_parameters(PRODUCTION)[_flat])
del _flat, _group, _fld, _md


# --- config files ----------------------------------------------------------------------------------
def _yaml_float(v: float) -> str:
    """repr, made a YAML 1.1 float (PyYAML/rcl read '8e-05' as a string: needs '8.0e-05')."""
    s = repr(float(v))
    if 'e' in s:
        mant, exp = s.split('e')
        if '.' not in mant:
            mant += '.0'
        if exp[0] not in '+-':
            exp = '+' + exp
        s = f'{mant}e{exp}'
    return s


def config_yaml(p: ControlProfile) -> str:
    """ROS 2 params-file text for profile ``p`` (nested groups; rcl flattens them to 'group.field')."""
    lines = ['# Generated by `python -m wmm_control.params --write-config <dir>` from params.py: '
             'do not edit.',
             f'# Control profile {p.name!r}; SI units (m, rad, s, kg, N m).',
             '/**:', '  ros__parameters:', f'    profile: {p.name}']
    flat = profile_to_parameters(p)
    lines.append(f'    v_R: {_yaml_float(flat["v_R"])}')
    for g in _GROUPS:
        lines.append(f'    {g}:')
        for name, value in flat.items():
            if name.startswith(g + '.'):
                spec = PARAMETER_SPECS[name]
                lines.append(f'      {name.split(".", 1)[1]}: {_yaml_float(value)}   # [{spec.unit}]')
    return '\n'.join(lines) + '\n'


def write_config(directory) -> list:
    """Write <dir>/paper.yaml and <dir>/production.yaml; returns the paths."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, p in PROFILES.items():
        path = d / f'{name}.yaml'
        path.write_text(config_yaml(p))
        paths.append(path)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--write-config', metavar='DIR', help='write paper.yaml and production.yaml')
    ap.add_argument('--show', metavar='PROFILE', help='print the flat parameters of a profile')
    a = ap.parse_args(argv)
    if a.write_config:
        for path in write_config(a.write_config):
            print(path)
    if a.show:
        for k, v in profile_to_parameters(load_profile(a.show)).items():
            print(f'{k} = {v!r} [{PARAMETER_SPECS[k].unit}]')
    if not (a.write_config or a.show):
        ap.print_help()
    return 0


for _p in PROFILES.values():
    validate_profile(_p)
del _p

if __name__ == '__main__':
    sys.exit(main())
