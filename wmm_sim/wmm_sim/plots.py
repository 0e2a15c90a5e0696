"""The paper's Figs. 10-18 (and the wheel signals) as PNG files from a series dict.

``make_figures(series, out_dir, title=...)`` takes a dict of numpy arrays named as in
:mod:`wmm_sim.series` (SI units; ``t`` in s) -- every signal optional -- and writes one PNG per figure
whose signals are present. Units at this edge: mm, mm/s, deg, deg/s, s, N m. A figure whose signals
are missing is skipped and reported through ``on_skip(figure, missing)`` (default: a printed line).
Matplotlib runs on the Agg backend (no display needed).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

MM = 1e3
DEG = 180.0 / np.pi
WELD_SPEED_MM_S = 7.5      # paper Sec. 5: the torch must move at 7.5 +- 1 mm/s
WELD_SPEED_TOL_MM_S = 1.0


@dataclass(frozen=True)
class Panel:
    """One axes: curves (signal, label, scale) against t, and the y label."""

    curves: Tuple[Tuple[str, str, float], ...]
    ylabel: str
    optional: Tuple[Tuple[str, str, float], ...] = ()  # drawn dashed when present (e.g. ground truth)


@dataclass(frozen=True)
class Figure:
    name: str
    caption: str
    panels: Tuple[Panel, ...]
    beginning: bool = False  # paper "at beginning": first BEGINNING_S seconds only


BEGINNING_S = 10.0
PATH_ZOOM_S = 3.0   # Fig. 10 zoom: the paper's errors converge in about 3 s

FIGURES: Tuple[Figure, ...] = (
    Figure('fig11_errors_e1_e3', 'Fig. 11  Tracking errors e1, e2, e3 at beginning', (
        Panel((('e1', 'e1 (touch sensor)', MM),), 'e1 [mm]', (('e1_true', 'e1 true', MM),)),
        Panel((('e2', 'e2 (touch sensor)', MM),), 'e2 [mm]', (('e2_true', 'e2 true', MM),)),
        Panel((('e3', 'e3 (touch sensor)', DEG),), 'e3 [deg]', (('e3_true', 'e3 true', DEG),))), True),
    Figure('fig12_errors_e4_e6', 'Fig. 12  Tracking errors e4, e5, e6 at beginning', (
        Panel((('e4', 'e4', MM),), 'e4 [mm]'), Panel((('e5', 'e5', MM),), 'e5 [mm]'),
        Panel((('e6', 'e6', DEG),), 'e6 [deg]')), True),
    Figure('fig13_joint_angles', 'Fig. 13  Angles of the revolute joints th1, th2, th3', (
        Panel((('th1', 'th1', DEG), ('th2', 'th2', DEG), ('th3', 'th3', DEG)), 'joint angle [deg]'),)),
    Figure('fig14_sliding_surfaces', 'Fig. 14  Sliding surfaces s1, s2', (
        Panel((('s1', 's1', MM),), 's1 [mm/s]'), Panel((('s2', 's2', DEG),), 's2 [deg/s]'))),
    Figure('fig15_platform_velocity', 'Fig. 15  Linear and angular velocities of the mobile platform', (
        Panel((('v_P', 'v_P', MM),), 'v_P [mm/s]', (('v_P_est', 'v_P from encoders', MM),)),
        Panel((('w_P', 'w_P', DEG),), 'w_P [deg/s]', (('w_P_est', 'w_P from encoders', DEG),)))),
    Figure('fig16_torch_velocity', 'Fig. 16  Linear and angular velocities of the welding point', (
        Panel((('v_E', 'v_E', MM),), 'v_E [mm/s]'), Panel((('w_E', 'w_E', DEG),), 'w_E [deg/s]'))),
    Figure('fig17_errors_e1_e3_run', 'Fig. 17  Tracking errors e1, e2, e3 over the run (measured vs true)', (
        Panel((('e1', 'e1 (touch sensor)', MM),), 'e1 [mm]', (('e1_true', 'e1 true', MM),)),
        Panel((('e2', 'e2 (touch sensor)', MM),), 'e2 [mm]', (('e2_true', 'e2 true', MM),)),
        Panel((('e3', 'e3 (touch sensor)', DEG),), 'e3 [deg]', (('e3_true', 'e3 true', DEG),)))),
    Figure('fig18_errors_e4_e6_run', 'Fig. 18  Tracking errors e4, e5, e6 over the run', (
        Panel((('e4', 'e4', MM),), 'e4 [mm]'), Panel((('e5', 'e5', MM),), 'e5 [mm]'),
        Panel((('e6', 'e6', DEG),), 'e6 [deg]'))),
    Figure('wheels', 'Wheel angular velocities and torques (sliding-mode controller)', (
        Panel((('w_rw', 'right wheel w_rw', DEG), ('w_lw', 'left wheel w_lw', DEG)), 'wheel speed [deg/s]'),
        Panel((('tau_rw', 'right wheel tau_rw', 1.0), ('tau_lw', 'left wheel tau_lw', 1.0)), 'torque [N m]'))),
)
PATH_SIGNALS = ('X_E', 'Y_E', 'X_R', 'Y_R')


def figure_signals(fig: Figure) -> List[str]:
    return [c[0] for p in fig.panels for c in p.curves]


def missing_signals(series: Mapping[str, np.ndarray]) -> Dict[str, List[str]]:
    """figure name -> required signals absent (or all-NaN) in ``series``; empty list: drawable."""
    def ok(k):
        return k in series and len(series[k]) == len(series.get('t', [])) and np.isfinite(
            np.asarray(series[k], dtype=float)).any()
    out = {'fig10_torch_path': [k for k in PATH_SIGNALS if not ok(k)]}
    if 't' not in series:
        out = {k: ['t'] for k in out}
    for fig in FIGURES:
        out[fig.name] = ['t'] if 't' not in series else [k for k in figure_signals(fig) if not ok(k)]
    return out


def _plt():
    import matplotlib
    matplotlib.use('Agg', force=True)
    import matplotlib.pyplot as plt
    return plt


PHASE_COLOURS = {'acquire': 'tab:purple', 'pre_flow': 'tab:cyan', 'arc_start': 'tab:orange',
                 'travel': 'tab:red', 'arc_recovery': 'tab:olive', 'ramp_down': 'tab:pink', 'crater_fill': 'tab:brown',
                 'post_flow': 'tab:gray'}


def phase_spans(s: Mapping[str, np.ndarray]) -> List[Tuple[str, float, float]]:
    """(phase, t_start, t_end) of each weld-cycle phase run in the series (``phase_index`` of a
    ``--cycle weld`` run; empty without it), in order; idle and done are left out."""
    if 'phase_index' not in s or 't' not in s or not len(s['t']):
        return []
    from wmm_control.weld_cycle import PHASES
    t = np.asarray(s['t'], dtype=float)
    idx = np.asarray(s['phase_index'], dtype=float)
    edges = [0] + [k for k in range(1, len(idx)) if idx[k] != idx[k - 1]] + [len(idx)]
    out = []
    for a, b in zip(edges, edges[1:]):
        i = int(idx[a])
        name = PHASES[i] if 0 <= i < len(PHASES) else ''
        if name in PHASE_COLOURS:
            out.append((name, float(t[a]), float(t[b - 1]) + (float(t[1] - t[0]) if len(t) > 1 else 0.0)))
    return out


def _time_figure(plt, fig: Figure, s: Mapping[str, np.ndarray], title: str):
    t = np.asarray(s['t'], dtype=float)
    sel = slice(None)
    if fig.beginning and len(t) and t[-1] - t[0] > BEGINNING_S:
        sel = t - t[0] <= BEGINNING_S
    f, axes = plt.subplots(len(fig.panels), 1, sharex=True, figsize=(8, 2.3 * len(fig.panels) + 0.8),
                           squeeze=False)
    for ax, panel in zip(axes[:, 0], fig.panels):
        for key, label, scale in panel.curves:
            ax.plot(t[sel], np.asarray(s[key], dtype=float)[sel] * scale, label=label, lw=1.4)
        for key, label, scale in panel.optional:
            if key in s and len(s[key]) == len(t):
                ax.plot(t[sel], np.asarray(s[key], dtype=float)[sel] * scale, '--', label=label, lw=1.0)
        if fig.name == 'fig16_torch_velocity' and panel.curves[0][0] == 'v_E':
            ax.axhspan(WELD_SPEED_MM_S - WELD_SPEED_TOL_MM_S, WELD_SPEED_MM_S + WELD_SPEED_TOL_MM_S,
                       color='tab:green', alpha=0.15, label='7.5 +- 1 mm/s')
        ax.axhline(0.0, color='0.6', lw=0.6)
        t_lo, t_hi = (t[sel][0], t[sel][-1]) if len(t[sel]) else (0.0, 0.0)
        for i, (name, a, b) in enumerate(phase_spans(s)):     # the weld cycle's phases on the time axis
            if b >= t_lo and a <= t_hi:
                ax.axvspan(max(a, t_lo), min(b, t_hi), color=PHASE_COLOURS[name], alpha=0.08,
                           label=name if ax is axes[0, 0] else None)
        ax.set_ylabel(panel.ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    axes[-1, 0].set_xlabel('time t [s]')
    f.suptitle(f'{title}\n{fig.caption}' if title else fig.caption, fontsize=10)
    f.tight_layout()
    return f


def _path_figure(plt, s: Mapping[str, np.ndarray], title: str):
    t = np.asarray(s['t'], dtype=float)
    f, axes = plt.subplots(1, 2, figsize=(11, 5))
    begin = (t - t[0] <= PATH_ZOOM_S) if len(t) else slice(None)
    for ax, sel, sub in ((axes[0], slice(None), 'whole run'), (axes[1], begin, f'first {PATH_ZOOM_S:g} s (zoom)')):
        ax.plot(np.asarray(s['X_R'])[sel] * MM, np.asarray(s['Y_R'])[sel] * MM, '-', color='tab:red',
                lw=2.0, label='reference R (seam) X_R, Y_R')
        ax.plot(np.asarray(s['X_E'])[sel] * MM, np.asarray(s['Y_E'])[sel] * MM, '--', color='tab:blue',
                lw=1.3, label='torch E  X_E, Y_E')
        ax.set_xlabel('X [mm]')
        ax.set_ylabel('Y [mm]')
        ax.set_title(sub, fontsize=9)
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, alpha=0.3)
        ax.legend(loc='best', fontsize=8)
    cap = 'Fig. 10  Trajectory of the torch (end-effector) and its reference'
    f.suptitle(f'{title}\n{cap}' if title else cap, fontsize=10)
    f.tight_layout()
    return f


def make_figures(series: Mapping[str, np.ndarray], out_dir, title: str = '',
                 on_skip: Optional[Callable[[str, Sequence[str]], None]] = None, dpi: int = 110) -> List[Path]:
    """Write the figures drawable from ``series`` into ``out_dir``; returns their paths (PNG)."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    skip = on_skip or (lambda name, miss: print(f'plots: skipped {name}: missing {", ".join(miss)}'))
    missing = missing_signals(series)
    written: List[Path] = []

    def save(f, name):
        path = out / f'{name}.png'
        f.savefig(path, dpi=dpi)
        plt.close(f)
        written.append(path)

    if missing['fig10_torch_path']:
        skip('fig10_torch_path', missing['fig10_torch_path'])
    else:
        save(_path_figure(plt, series, title), 'fig10_torch_path')
    for fig in FIGURES:
        if missing[fig.name]:
            skip(fig.name, missing[fig.name])
            continue
        save(_time_figure(plt, fig, series, title), fig.name)
    return written
