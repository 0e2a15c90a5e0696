"""``make plot BAG=...``: the paper's figures from any WMM bag (sim or robot).

bag -> series (:mod:`wmm_sim.series` names, SI) -> :func:`wmm_sim.plots.make_figures`. The time base is
the header stamps of ``/wmm/tracking_error`` (else ``/wmm/joint_states``); every other topic is matched
by stamp (exact in lockstep bags) or interpolated (robot bags). Ground truth ``/wmm/sim/*`` is used
when the bag has it (sim), else the robot's own estimates (``/wmm/odom``). Derived signals:

- torch pose (X_E, Y_E, Phi_E) = platform pose (+) FK of th1..th3 (Eq. 2-7, 15; ``torch_world_pose``);
- reference point R = E + Rot(Phi_E) (e1, e2) (Eq. 18: E_T is R - E in the torch frame);
- v_E = dE/dt projected on the seam tangent at R (heading Phi_R = Phi_E + e3), w_E = dPhi_E/dt;
- e4..e6 from the joint angles (Eq. 32, ``platform_error``) when the bag has no /wmm/platform_error.

Missing signals only skip the figures that need them (the skipped ones are listed).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from wmm_control import topics as T
from wmm_sim.bag import BagError, BagReader


def _stamp_ns(msg) -> int:
    st = msg.header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


# topic -> list of (signal, extractor)
_EXTRACT: Dict[str, List[Tuple[str, Callable]]] = {
    T.TRACKING_ERROR: [('e1', lambda m: m.e1), ('e2', lambda m: m.e2), ('e3', lambda m: m.e3),
                       ('e_valid', lambda m: float(m.valid))],
    T.SIM_TRUE_TRACKING_ERROR: [('e1_true', lambda m: m.e1), ('e2_true', lambda m: m.e2),
                                ('e3_true', lambda m: m.e3)],
    T.JOINT_STATES: [(f'th{i + 1}', (lambda i: lambda m: m.position[i] if len(m.position) > i else math.nan)(i))
                     for i in range(3)],
    T.ARM_JOINT_VELOCITY_CMD: [(f'th{i + 1}_dot', (lambda i: lambda m: m.velocity[i])(i)) for i in range(3)]
    + [('arm_saturated', lambda m: float(m.saturated)), ('near_singular', lambda m: float(m.near_singular))],
    T.PLATFORM_ERROR: [(k, (lambda k: lambda m: getattr(m, k))(k))
                       for k in ('e4', 'e5', 'e6', 'e4_dot', 'e5_dot', 'e6_dot', 's1', 's2', 'psi')],
    T.PLATFORM_MOTION: [('v_P_est', lambda m: m.v), ('w_P_est', lambda m: m.w)],
    T.WHEEL_ENCODERS: [('w_rw', lambda m: m.right_speed), ('w_lw', lambda m: m.left_speed)],
    T.BASE_WHEEL_TORQUE_CMD: [('tau_rw', lambda m: m.right_torque), ('tau_lw', lambda m: m.left_torque),
                              ('wheel_saturated', lambda m: float(m.saturated))],
}
_POSE = [('X_P', lambda m: m.pose.pose.position.x), ('Y_P', lambda m: m.pose.pose.position.y),
         ('Phi_P', lambda m: _yaw(m.pose.pose.orientation)),
         ('v_P', lambda m: m.twist.twist.linear.x), ('w_P', lambda m: m.twist.twist.angular.z)]


def _on_base(stamps: np.ndarray, values: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Values at the base stamps: exact stamp match where possible, else linear interpolation
    (NaN outside the topic's time span)."""
    order = np.argsort(stamps, kind='stable')
    stamps, values = stamps[order], values[order]
    idx = np.searchsorted(stamps, base)
    idx_c = np.clip(idx, 0, len(stamps) - 1)
    exact = stamps[idx_c] == base
    if exact.all():
        return values[idx_c]
    out = np.interp(base.astype(float), stamps.astype(float), values)
    out[exact] = values[idx_c[exact]]
    out[(base < stamps[0]) | (base > stamps[-1])] = np.nan
    return out


def series_from_bag(reader: BagReader, profile: Optional[str] = None) -> Tuple[Dict[str, np.ndarray], List[str]]:
    """(series, notes): the signals the bag gives, on the stamps of its sensor topic."""
    notes: List[str] = []
    pose_topic = T.SIM_GROUND_TRUTH if T.SIM_GROUND_TRUTH in reader.topics else (
        T.ODOM if T.ODOM in reader.topics else None)
    extract = {t: ex for t, ex in _EXTRACT.items() if t in reader.topics}
    if pose_topic:
        extract[pose_topic] = _POSE
        if pose_topic == T.ODOM:
            notes.append('platform pose/velocity from /wmm/odom (no ground truth in the bag)')
    base_topic = next((t for t in (T.TRACKING_ERROR, T.JOINT_STATES) if t in reader.topics), None)
    if base_topic is None:
        raise BagError(f'bag {reader.path} has neither {T.TRACKING_ERROR} nor {T.JOINT_STATES}: nothing to plot')
    raw: Dict[str, Tuple[List[int], Dict[str, List[float]]]] = {
        t: ([], {name: [] for name, _ in ex}) for t, ex in extract.items()}
    for msg, obj in reader.decoded(list(extract)):
        stamps, cols = raw[msg.topic]
        stamps.append(_stamp_ns(obj))
        for name, fn in extract[msg.topic]:
            cols[name].append(float(fn(obj)))
    base_ns = np.unique(np.asarray(raw[base_topic][0], dtype=np.int64))
    if len(base_ns) == 0:
        raise BagError(f'bag {reader.path} has no {base_topic} messages')
    series: Dict[str, np.ndarray] = {'t': (base_ns - base_ns[0]) / 1e9}
    for topic, (stamps, cols) in raw.items():
        if not stamps:
            notes.append(f'{topic} has no messages')
            continue
        order = np.argsort(np.asarray(stamps, dtype=np.int64), kind='stable')
        st = np.asarray(stamps, dtype=np.int64)[order]
        for name, vals in cols.items():
            v = np.asarray(vals, dtype=float)[order]
            if name == 'Phi_P':
                v = np.unwrap(v)  # continuous heading (yaw from quaternions wraps at +-pi)
            series[name] = _on_base(st, v, base_ns)
    _derive(series, reader, profile, notes)
    return series, notes


def _derive(s: Dict[str, np.ndarray], reader: BagReader, profile: Optional[str], notes: List[str]) -> None:
    from wmm_control.errors import platform_error
    from wmm_control.kinematics import torch_world_pose
    from wmm_control.params import load_profile
    name = profile or reader.custom_data.get('wmm.profile') or 'production'
    g = load_profile(name).geometry
    have = lambda *ks: all(k in s for k in ks)  # noqa: E731
    if have('th1', 'th2', 'th3') and not have('e4', 'e5', 'e6'):
        e = np.array([platform_error((a, b, c), g) for a, b, c in zip(s['th1'], s['th2'], s['th3'])])
        s['e4'], s['e5'], s['e6'] = e[:, 0], e[:, 1], e[:, 2]
        notes.append('e4..e6 computed from the joint angles (Eq. 32)')
    if not have('X_P', 'Y_P', 'Phi_P', 'th1', 'th2', 'th3'):
        return
    pose = np.array([torch_world_pose((x, y, p), (a, b, c), g) for x, y, p, a, b, c in
                     zip(s['X_P'], s['Y_P'], s['Phi_P'], s['th1'], s['th2'], s['th3'])])
    s['X_E'], s['Y_E'], s['Phi_E'] = pose[:, 0], pose[:, 1], pose[:, 2]
    e1, e2, e3 = ((s['e1_true'], s['e2_true'], s['e3_true']) if have('e1_true', 'e2_true', 'e3_true')
                  else (s.get('e1'), s.get('e2'), s.get('e3')))
    if e1 is not None and e2 is not None:
        c, sn = np.cos(s['Phi_E']), np.sin(s['Phi_E'])
        s['X_R'] = s['X_E'] + c * e1 - sn * e2
        s['Y_R'] = s['Y_E'] + sn * e1 + c * e2
    t = s['t']
    if len(t) >= 3:
        dX, dY = np.gradient(s['X_E'], t), np.gradient(s['Y_E'], t)
        phi_r = s['Phi_E'] + (e3 if e3 is not None else 0.0)
        s['v_E'] = dX * np.cos(phi_r) + dY * np.sin(phi_r)
        s['w_E'] = np.gradient(s['Phi_E'], t)


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog='plot_bag', description='Figures 10-18 of the paper from a WMM bag.')
    ap.add_argument('bag', help='bag directory or .mcap file')
    ap.add_argument('--out', default=None, help='output directory (default: <bag>/plots)')
    ap.add_argument('--title', default=None, help='figure title (default: the bag name)')
    ap.add_argument('--profile', default=None, help='control profile for the geometry (default: from the bag)')
    opts = ap.parse_args(argv)
    try:
        reader = BagReader(opts.bag)
        if reader.damage:
            print(f'plot_bag: warning: {reader.damage}; plotting the healthy part', file=sys.stderr)
        series, notes = series_from_bag(reader, opts.profile)
    except (BagError, ValueError) as exc:
        print(f'plot_bag: error: {exc}', file=sys.stderr)
        return 2
    from wmm_sim.plots import make_figures
    bag_dir = Path(opts.bag) if Path(opts.bag).is_dir() else Path(opts.bag).parent
    out = Path(opts.out) if opts.out else bag_dir / 'plots'
    for n in notes:
        print(f'plot_bag: {n}')
    files = make_figures(series, out, title=opts.title or bag_dir.name,
                         on_skip=lambda f, miss: print(f'plot_bag: skipped {f}: the bag lacks {", ".join(miss)}'))
    print(f'plot_bag: wrote {len(files)} figure(s) to {out}')
    return 0 if files else 1


if __name__ == '__main__':
    sys.exit(main())
