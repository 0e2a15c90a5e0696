"""A weld record (wmm_control.weld_record) plotted along the seam: current, voltage, travel speed and
heat input per millimetre, each with its procedure window shaded, the flagged stretches marked, the
millimetres not checked (ramp up, ramp down, crater) drawn lighter."""
from __future__ import annotations

from pathlib import Path

from wmm_control.weld_record import QUANTITY_COLUMN

PANELS = (('current', 'current [A]'), ('voltage', 'voltage [V]'), ('travel_speed', 'travel speed [mm/s]'),
          ('heat_input', 'heat input [kJ/mm]'))


def plot_record(d: dict, path) -> Path:
    """Write the figure of record ``d`` to ``path`` (PNG); returns the path."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    cols = d['columns']
    rows = d.get('rows') or []
    ix = {c: i for i, c in enumerate(cols)}
    x = [r[ix['distance_m']] for r in rows]
    checked = [bool(r[ix['checked']]) for r in rows]
    windows = (d.get('procedure') or {}).get('windows') or {}
    fig, axes = plt.subplots(len(PANELS), 1, figsize=(10, 9), sharex=True)
    for ax, (q, label) in zip(axes, PANELS):
        col, factor = QUANTITY_COLUMN[q]
        y = [r[ix[col]] for r in rows]
        w = windows.get(q)
        if w:
            ax.axhspan(w['min'] * factor, w['max'] * factor, color='tab:green', alpha=0.15, label='window')
        for f in d.get('flagged', ()):
            if f['quantity'] == q:
                ax.axvspan(f['start_m'], f['end_m'], color='tab:red', alpha=0.25)
        yc = [v if c else None for v, c in zip(y, checked)]
        yu = [v if not c else None for v, c in zip(y, checked)]
        ax.plot(x, [float('nan') if v is None else v for v in yu], color='0.6', lw=0.8, label='not checked')
        ax.plot(x, [float('nan') if v is None else v for v in yc], color='tab:blue', lw=1.0, label='checked')
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        if w:        # the window in view even when a ramp's heat input runs far above it
            lo, hi = w['min'] * factor, w['max'] * factor
            span = hi - lo
            vals = [v for v in yc if v is not None] or [lo, hi]
            ax.set_ylim(min(lo, min(vals)) - 0.5 * span, max(hi, max(vals)) + 0.5 * span)
    axes[0].legend(loc='upper right', fontsize=8)
    axes[-1].set_xlabel('distance along the seam [m]')
    fig.suptitle(f'{d.get("name", "weld record")}: {d.get("verdict")} ({d.get("verdict_reason", "")})', fontsize=10)
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=100)
    plt.close(fig)
    return p


__all__ = ['plot_record', 'PANELS']
