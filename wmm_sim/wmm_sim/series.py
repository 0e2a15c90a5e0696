"""Signal names and units of a simulation time series (``closed_loop.run`` -> dict of numpy arrays).

One row per control step k (t_k = k / control_rate_hz): the measured inputs the controllers saw at t_k,
their outputs, and the plant's ground truth at t_k. SI units (as everywhere inside the code); plots
and metrics convert to mm/deg at the edge. Bags written by the sim graph use the same names.
"""
from __future__ import annotations

from typing import Dict, Mapping

import numpy as np

# name -> (unit, description)
SIGNALS: Dict[str, tuple] = {
    't': ('s', 'simulation time of the control step'),
    # torch tracking error E_T (Eq. 18): as measured (touch sensor, Eq. 48) and true (geometry)
    'e1': ('m', 'e1 measured by the touch sensor (Eq. 48)'),
    'e2': ('m', 'e2 measured'),
    'e3': ('rad', 'e3 measured'),
    'e_valid': ('bool', 'touch-sensor reading valid (in contact, in range)'),
    'e1_true': ('m', 'e1 w.r.t. the contact point R, from the true poses (Eq. 18)'),
    'e2_true': ('m', 'e2 true'),
    'e3_true': ('rad', 'e3 true'),
    'in_contact': ('bool', 'roller in contact with the seam wall (true geometry)'),
    # platform error E_mb (Eq. 32 corrected) and the sliding-mode state (Eq. 34-35)
    'e4': ('m', 'e4 = xE (from the measured joint angles)'),
    'e5': ('m', 'e5 = yE - D'),
    'e6': ('rad', 'e6 = th1 + th2 + th3 - pi/2'),
    'e4_dot': ('m/s', "e4'"),
    'e5_dot': ('m/s', "e5'"),
    'e6_dot': ('rad/s', "e6'"),
    's1': ('m/s', 'sliding surface s1'),
    's2': ('rad/s', 'sliding surface s2'),
    'psi': ('-', 'bounding function psi(e6) (Eq. 35)'),
    # arm
    'th1': ('rad', 'joint angle th1 (true)'),
    'th2': ('rad', 'joint angle th2 (true)'),
    'th3': ('rad', 'joint angle th3 (true)'),
    'th1_dot': ('rad/s', "commanded joint rate th1' (Eq. 26)"),
    'th2_dot': ('rad/s', "commanded th2'"),
    'th3_dot': ('rad/s', "commanded th3'"),
    # platform
    'v_P': ('m/s', 'platform linear velocity (true)'),
    'w_P': ('rad/s', 'platform angular velocity (true)'),
    'v_P_est': ('m/s', 'platform linear velocity estimated from the encoders'),
    'w_P_est': ('rad/s', 'platform angular velocity estimated from the encoders'),
    'X_P': ('m', 'platform centre X (true)'),
    'Y_P': ('m', 'platform centre Y (true)'),
    'Phi_P': ('rad', 'platform heading (true, unwrapped)'),
    'w_rw': ('rad/s', 'right wheel speed (true)'),
    'w_lw': ('rad/s', 'left wheel speed (true)'),
    'tau_rw': ('N m', 'right wheel torque command'),
    'tau_lw': ('N m', 'left wheel torque command'),
    # torch and reference
    'v_E': ('m/s', 'torch speed along the seam (velocity projected on the tangent at R)'),
    'w_E': ('rad/s', 'torch angular rate Phi_E\''),
    'X_E': ('m', 'torch tip X (true)'),
    'Y_E': ('m', 'torch tip Y (true)'),
    'Phi_E': ('rad', 'torch heading (true)'),
    'X_R': ('m', 'reference point R (touch-sensor contact point on the seam) X'),
    'Y_R': ('m', 'reference point R Y'),
    's_R': ('m', 'arc length of R along the seam'),
    # flags
    'arm_saturated': ('bool', 'joint-rate command scaled to its limit'),
    'near_singular': ('bool', 'damped least squares near th2 = 0/pi'),
    'wheel_saturated': ('bool', 'a wheel torque hit its limit'),
    'safe_stop': ('bool', 'a controller issued the safe zero command (invalid input)'),
}

BOOL_SIGNALS = frozenset(k for k, (u, _) in SIGNALS.items() if u == 'bool')

# with the weld cycle (sim parameter weld_cycle): the cycle's state at t_k, beside the rows above
CYCLE_SIGNALS: Dict[str, tuple] = {
    'v_r': ('m/s', "reference speed v_R(t) of the supervisor's CycleCommand stamped t_k"),
    'cycle_enable': ('bool', 'CycleCommand.enable: the controllers may move'),
    'phase_index': ('-', 'index of CycleCommand.phase in wmm_control.weld_cycle.PHASES (-1: none yet)'),
    'gas_on': ('bool', 'shielding gas valve open (the weld board, as read at t_k)'),
    'arc_on': ('bool', 'arc contactor closed'),
    'arc_established': ('bool', "the power source's arc-established signal"),
}
CYCLE_BOOL = frozenset(k for k, (u, _) in CYCLE_SIGNALS.items() if u == 'bool')


def unit(name: str) -> str:
    """Unit of a signal; KeyError names the valid signals."""
    try:
        return SIGNALS[name][0]
    except KeyError:
        raise KeyError(f'unknown signal {name!r}; valid: {", ".join(SIGNALS)}') from None


class SeriesRecorder:
    """Collects one row (a dict with every signal) per control step, then hands out numpy arrays."""

    def __init__(self):
        self._rows: list = []
        self._checked = False

    def append(self, row: Mapping[str, float]) -> None:
        if not self._checked:                  # the first row fixes the layout: check it once
            missing = SIGNALS.keys() - row.keys()
            if missing:
                raise KeyError(f'series row misses {sorted(missing)}')
            self._checked = True
        self._rows.append(row)

    def __len__(self) -> int:
        return len(self._rows)

    def arrays(self) -> Dict[str, np.ndarray]:
        rows = self._rows
        return {k: np.fromiter((r[k] for r in rows), dtype=bool if k in BOOL_SIGNALS else float,
                               count=len(rows))
                for k in SIGNALS}


def validate_series(series: Mapping[str, np.ndarray]) -> int:
    """Check that every signal is present with one common length; returns that length."""
    missing = [k for k in SIGNALS if k not in series]
    if missing:
        raise ValueError(f'series lacks signals {missing}')
    n = len(series['t'])
    bad = [k for k in SIGNALS if len(series[k]) != n]
    if bad:
        raise ValueError(f'signals {bad} do not have the length of t ({n})')
    return n
