"""The weld record: how one seam was made, millimetre by millimetre, against its procedure (ROS-free).

One builder for the live supervisor and for the record rebuilt from a bag (``wmm_sim weld_report``):
both feed :class:`RecordBuilder` one :class:`StepSample` per weld-cycle step (the step's stamp t_k,
phase and reference speed v_r of /wmm/cycle, the power source's read-back of /wmm/weld/state, E_T of
/wmm/tracking_error stamped t_k), so a record is a function of recorded topics alone.

- Distance along the seam: s_k = s_{k-1} + v_r,{k-1} (t_k - t_{k-1}), the reference point's progress
  (the cycle's own distance, weld_cycle.WeldCycle.s_ref); the torch is e1 behind it along its heading
  (E_T = R - E in the torch frame, Eq. 18), so the torch is at p_k = s_k - e1_k.
- Travel speed: the torch's speed along the seam, v = (p_last - p_0) / (t_last - t_0) over a
  millimetre's samples, from the step before its first (the welding travel speed; the platform's v_P
  differs from it on a curved seam by the arm's reach).
- Every millimetre welded (samples with the arc established) is one row: its start distance, the time
  it was reached (from the record's first step), the phase at its end, the means of I, U and e1..e3
  over its samples, its travel speed v and its heat input (EN 1011-1)

      Q = k * mean(U I) / v     [kJ/mm]  (U I / v in J/m, times 1e-6)

  with k the process's thermal efficiency (weld_schedule.THERMAL_EFFICIENCY). A millimetre whose speed
  is not above 0 (the torch standing still) has no heat input (null).
- The windows of the procedure are checked on the millimetres of steady travel: every sample in phase
  ``travel`` with v_r at the goal's travel speed (the ramp up after the strike, the ramp down and the
  crater are recorded, not checked: their speed is not the procedure's). Consecutive checked
  millimetres outside a window are one stretch ``{quantity, start_m, end_m, worst}`` (worst: the value
  farthest outside).
- Summary: min/mean/max of each quantity over the checked millimetres, the arc-on time, the length
  welded, the millimetres welded and checked.
- Verdict: INCOMPLETE when the cycle did not complete (aborted, cancelled, or not finished: what was
  welded is still there), else FLAGGED when a stretch is outside a window or nothing could be checked,
  else PASS.

Size: a row is ~80 bytes of JSON, so a 10 m weld is ~0.8 MB (wmm_control/test/test_weld_record.py
measures it with this builder).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple

from wmm_control.weld_schedule import THERMAL_EFFICIENCY, WINDOWS, WeldSchedule

FORMAT = 'wmm.weld_record'
VERSION = 1
BIN_M = 1e-3                       # one row per millimetre welded
PASS, FLAGGED, INCOMPLETE = 'PASS', 'FLAGGED', 'INCOMPLETE'
VERDICTS = (PASS, FLAGGED, INCOMPLETE)
OUTCOMES = ('COMPLETED', 'CANCELLED', 'ABORTED')   # wmm_msgs/action/Weld Result.outcome 0, 1, 2
CHECKED_PHASE = 'travel'
# the rows' columns: name, rounding (decimals) in the file
COLUMNS: Tuple[Tuple[str, Optional[int]], ...] = (
    ('distance_m', 4), ('time_s', 3), ('phase', None), ('current_a', 2), ('voltage_v', 3),
    ('travel_speed_mm_s', 3), ('heat_input_kj_mm', 4), ('e1_mm', 4), ('e2_mm', 4), ('e3_deg', 3),
    ('checked', None))
# window quantity -> (row column, factor from the schedule's SI value to the column's unit)
QUANTITY_COLUMN = {'current': ('current_a', 1.0), 'voltage': ('voltage_v', 1.0),
                   'travel_speed': ('travel_speed_mm_s', 1e3), 'heat_input': ('heat_input_kj_mm', 1.0)}
SUMMARY_COLUMNS = ('current_a', 'voltage_v', 'travel_speed_mm_s', 'heat_input_kj_mm', 'e1_mm', 'e2_mm',
                   'e3_deg')
_EPS_SPEED = 1e-9                  # [m/s] v_r counts as at the goal speed within this


def heat_input_kj_mm(k: float, voltage_v: float, current_a: float, speed_m_s: float) -> float:
    """Q = k U I / v in kJ/mm (EN 1011-1); nan when v <= 0 or an input is not finite."""
    if not all(math.isfinite(x) for x in (k, voltage_v, current_a, speed_m_s)) or speed_m_s <= 0.0:
        return math.nan
    return k * voltage_v * current_a / speed_m_s * 1e-6


@dataclass(frozen=True)
class Procedure:
    """What the record checks against: the process's k and the four windows, in the schedule's units
    (A, V, m/s, kJ/mm)."""

    schedule: str
    process: str
    current_setpoint: float
    voltage_setpoint: float
    windows: Tuple[Tuple[str, float, float], ...]     # (quantity, min, max)

    @property
    def thermal_efficiency(self) -> float:
        return THERMAL_EFFICIENCY[self.process]

    @classmethod
    def from_schedule(cls, s: WeldSchedule) -> 'Procedure':
        return cls(s.name, s.process, s.current_setpoint, s.voltage_setpoint,
                   tuple((q, *s.window(q)) for q, _ in WINDOWS))

    def to_dict(self) -> dict:
        units = dict(WINDOWS)
        return {'schedule': self.schedule, 'process': self.process,
                'thermal_efficiency': self.thermal_efficiency,
                'current_setpoint_a': self.current_setpoint, 'voltage_setpoint_v': self.voltage_setpoint,
                'windows': {q: {'min': lo, 'max': hi, 'unit': units[q]} for q, lo, hi in self.windows}}

    @classmethod
    def from_dict(cls, d: dict) -> 'Procedure':
        """The inverse of :meth:`to_dict` (the procedure a record or its announcement carries)."""
        try:
            if d['process'] not in THERMAL_EFFICIENCY:
                raise ValueError(f'unknown process {d["process"]!r}')
            windows = tuple((q, float(d['windows'][q]['min']), float(d['windows'][q]['max']))
                            for q, _ in WINDOWS)
            return cls(str(d['schedule']), d['process'], float(d['current_setpoint_a']),
                       float(d['voltage_setpoint_v']), windows)
        except (KeyError, TypeError) as exc:
            raise ValueError(f'not a weld procedure: missing {exc}') from None


@dataclass(frozen=True)
class StepSample:
    """One weld-cycle step as the record sees it."""

    t: float                 # [s] the step's stamp t_k
    phase: str               # the cycle's phase at t_k (/wmm/cycle)
    v_r: float               # [m/s] the reference speed at t_k (/wmm/cycle)
    arc_established: bool    # the power source's "arc established" (/wmm/weld/state)
    current: float           # [A] read-back
    voltage: float           # [V] read-back
    e1: float                # [m]
    e2: float                # [m]
    e3: float                # [rad]


def _round(v, nd):
    if nd is None:
        return v
    if v is None or not math.isfinite(v):
        return None
    r = round(v, nd)
    return 0.0 if r == 0 else r       # no -0.0


class _Bin:
    __slots__ = ('index', 't0', 'n', 'i', 'u', 'ui', 'e1', 'e2', 'e3', 'phase', 'checked', 'anchor', 'last')

    def __init__(self, index: int, t0: float, anchor: Tuple[float, float]):
        self.index, self.t0, self.n = index, t0, 0
        self.i = self.u = self.ui = self.e1 = self.e2 = self.e3 = 0.0
        self.phase, self.checked = '', True
        self.anchor = self.last = anchor            # (t, p): the torch before the bin, at its last sample

    def add(self, s: StepSample, checked: bool, p: float) -> None:
        self.n += 1
        self.i += s.current
        self.u += s.voltage
        self.ui += s.current * s.voltage
        self.last = (float(s.t), p)
        self.e1 += s.e1
        self.e2 += s.e2
        self.e3 += s.e3
        self.phase = s.phase
        self.checked = self.checked and checked

    def row(self, k: float) -> tuple:
        n = self.n
        dt = self.last[0] - self.anchor[0]
        v = (self.last[1] - self.anchor[1]) / dt if dt > 0.0 else math.nan
        q = k * (self.ui / n) / v * 1e-6 if v > 0.0 else math.nan
        return (self.index * BIN_M, self.t0, self.phase, self.i / n, self.u / n, v * 1e3, q,
                self.e1 / n * 1e3, self.e2 / n * 1e3, math.degrees(self.e3 / n), int(self.checked))


def record_name(robot: str, start: datetime, cycle_id: int) -> str:
    """``weld_<robot>_<YYYYmmdd-HHMMSS>_c<cycle_id>.json`` (robot: the namespace without slashes,
    'wmm' in the root namespace)."""
    r = (robot or '').strip('/').replace('/', '_') or 'wmm'
    return f'weld_{r}_{start.astimezone(timezone.utc).strftime("%Y%m%d-%H%M%S")}_c{int(cycle_id)}.json'


class RecordBuilder:
    """Feed :meth:`add` every step of one cycle (stamps increasing), then :meth:`finish`;
    :meth:`to_dict` / :meth:`to_json` at any time (a running cycle's record is INCOMPLETE)."""

    def __init__(self, procedure: Procedure, travel_speed: float, meta: Optional[dict] = None):
        if not (math.isfinite(travel_speed) and travel_speed > 0):
            raise ValueError(f'travel speed must be > 0, got {travel_speed!r}')
        self.procedure = procedure
        self.travel_speed = float(travel_speed)
        self.meta = dict(meta or {})
        self.k = procedure.thermal_efficiency
        self.t0: Optional[float] = None
        self._t: Optional[float] = None
        self._v_r = 0.0
        self.distance = 0.0            # [m] s_k
        self.arc_on_s = 0.0
        self.first_arc: Optional[float] = None   # [m] s where the arc was first established
        self.last_arc: Optional[float] = None
        self.rows: List[tuple] = []
        self._row_text: List[str] = []
        self._bin: Optional[_Bin] = None
        self.outcome: Optional[str] = None
        self.reason = ''
        self.steps = 0
        self._tp: Optional[Tuple[float, float]] = None    # (t, p) of the last step with a finite e1
        # arc restarts (arc_recovery), from the cycle's phases: each stretch between where the arc was last
        # established before the recovery and where it burned again is welded twice
        self.overlaps: List[dict] = []
        self._phase = ''
        self._lost_at: Optional[float] = None

    # --- input ----------------------------------------------------------------------------------
    def add(self, s: StepSample) -> None:
        if self.outcome is not None:
            raise RuntimeError('the record is finished')
        t = float(s.t)
        if self._t is not None:
            if t <= self._t:
                return                       # a repeated or older step: the record moves forward only
            dt = t - self._t
            self.distance += self._v_r * dt
            if s.arc_established:
                self.arc_on_s += dt
        else:
            self.t0 = t
        self._t = t
        self._v_r = float(s.v_r) if math.isfinite(s.v_r) else 0.0
        self.steps += 1
        if s.phase == 'arc_recovery' and self._phase != 'arc_recovery' and self.last_arc is not None:
            self._lost_at = self.last_arc
        self._phase = s.phase
        if self._lost_at is not None and s.arc_established and s.phase != 'arc_recovery':
            self.overlaps.append({'lost_at_m': _round(self._lost_at, 4), 'restruck_at_m': _round(self.distance, 4),
                                  'overlap_m': _round(self._lost_at - self.distance, 4)})
            self._lost_at = None
        prev_tp = self._tp
        p = self.distance - s.e1 if math.isfinite(s.e1) else math.nan
        if math.isfinite(p):
            self._tp = (t, p)
        if not s.arc_established:
            return
        values = (s.current, s.voltage, s.e1, s.e2, s.e3)
        if not all(math.isfinite(x) for x in values):
            return                           # a read-back marked invalid or no E_T: nothing to average
        if self.first_arc is None:
            self.first_arc = self.distance
        self.last_arc = self.distance
        index = int(math.floor(self.distance / BIN_M + 1e-9))
        b = self._bin
        if b is not None and index != b.index:
            self._close()
            b = None
        if b is None:
            b = self._bin = _Bin(index, t - self.t0, prev_tp if prev_tp is not None else (t, p))
        checked = s.phase == CHECKED_PHASE and s.v_r >= self.travel_speed - _EPS_SPEED
        b.add(s, checked, p)

    def _close(self) -> None:
        row = self._bin.row(self.k)
        self.rows.append(row)
        self._row_text.append(json.dumps([_round(v, nd) for v, (_, nd) in zip(row, COLUMNS)],
                                         separators=(',', ':')))
        self._bin = None

    def finish(self, outcome: Optional[str], reason: str = '') -> None:
        """The cycle ended with ``outcome`` (one of :data:`OUTCOMES`, None: unknown = not finished)."""
        if outcome is not None and outcome not in OUTCOMES:
            raise ValueError(f'outcome must be one of {OUTCOMES}, got {outcome!r}')
        if self._bin is not None:
            self._close()
        self.outcome = outcome or ''
        self.reason = reason or ''

    # --- output ---------------------------------------------------------------------------------
    def _rows(self) -> List[tuple]:
        """Every row, the open millimetre's too (a running record shows what was welded so far)."""
        return self.rows + ([self._bin.row(self.k)] if self._bin is not None else [])

    def stretches(self, rows: Sequence[tuple] = None) -> List[dict]:
        return flagged_stretches(self._rows() if rows is None else rows, self.procedure)

    def summary(self, rows: Sequence[tuple] = None) -> dict:
        rows = self._rows() if rows is None else rows
        names = [c for c, _ in COLUMNS]
        checked = [r for r in rows if r[names.index('checked')]]
        out = {'length_m': _round((self.last_arc - self.first_arc) if self.first_arc is not None else 0.0, 4),
               'arc_on_s': _round(self.arc_on_s, 3), 'welded_mm': len(rows), 'checked_mm': len(checked),
               'restarts': len(self.overlaps)}
        for c in SUMMARY_COLUMNS:
            i = names.index(c)
            nd = COLUMNS[i][1]
            vals = [r[i] for r in checked if math.isfinite(r[i])]
            out[c] = ({'min': _round(min(vals), nd), 'mean': _round(sum(vals) / len(vals), nd),
                       'max': _round(max(vals), nd)} if vals else None)
        return out

    def verdict(self, flagged: Sequence[dict] = None, summary: dict = None) -> Tuple[str, str]:
        flagged = self.stretches() if flagged is None else flagged
        summary = self.summary() if summary is None else summary
        if self.outcome != 'COMPLETED':
            return INCOMPLETE, (f'cycle {self.outcome.lower()}: {self.reason}' if self.outcome else
                                'the cycle has not finished')
        if flagged:
            return FLAGGED, f'{len(flagged)} stretch(es) outside the procedure\'s windows'
        if not summary['checked_mm']:
            return FLAGGED, 'no millimetre of steady travel to check against the windows'
        return PASS, f'{summary["checked_mm"]} mm of steady travel within every window'

    def to_dict(self, with_rows: bool = True) -> dict:
        rows = self._rows()
        flagged = self.stretches(rows)
        summary = self.summary(rows)
        verdict, why = self.verdict(flagged, summary)
        d = {'format': FORMAT, 'version': VERSION, **self.meta,
             'start_stamp': self.t0, 'procedure': self.procedure.to_dict(),
             'goal_travel_speed_m_s': self.travel_speed,
             'outcome': self.outcome or '', 'reason': self.reason,
             'verdict': verdict, 'verdict_reason': why, 'summary': summary, 'flagged': flagged,
             'overlaps': list(self.overlaps), 'columns': [c for c, _ in COLUMNS]}
        if with_rows:
            d['rows'] = [[_round(v, nd) for v, (_, nd) in zip(r, COLUMNS)] for r in rows]
        return d

    def to_json(self) -> str:
        """The record as JSON text: the header indented, one row a line (rows serialised once)."""
        d = self.to_dict(with_rows=False)
        head = json.dumps(d, indent=1)
        rows = list(self._row_text)
        if self._bin is not None:
            r = self._bin.row(self.k)
            rows.append(json.dumps([_round(v, nd) for v, (_, nd) in zip(r, COLUMNS)], separators=(',', ':')))
        return head[:-2] + ',\n "rows": [\n' + ',\n'.join(rows) + '\n ]\n}\n'

    @property
    def mean_heat_input(self) -> float:
        s = self.summary()['heat_input_kj_mm']
        return float(s['mean']) if s else 0.0


def flagged_stretches(rows: Sequence[tuple], procedure: Procedure) -> List[dict]:
    """The stretches of consecutive checked rows outside a window, per quantity, in distance order:
    ``{quantity, start_m, end_m, worst}`` (end_m: the end of the stretch's last millimetre)."""
    names = [c for c, _ in COLUMNS]
    i_checked, i_d = names.index('checked'), names.index('distance_m')
    out = []
    for q, lo, hi in procedure.windows:
        col, f = QUANTITY_COLUMN[q]
        i = names.index(col)
        nd = COLUMNS[i][1]
        lo, hi = lo * f, hi * f
        cur = None
        for r in rows:
            v = r[i]
            bad = bool(r[i_checked]) and math.isfinite(v) and not (lo <= v <= hi)
            if bad:
                excess = lo - v if v < lo else v - hi
                if cur is None:
                    cur = {'quantity': q, 'start_m': r[i_d], 'end_m': r[i_d] + BIN_M, 'worst': v, '_x': excess}
                else:
                    cur['end_m'] = r[i_d] + BIN_M
                    if excess > cur['_x']:
                        cur['worst'], cur['_x'] = v, excess
            elif cur is not None:
                out.append(cur)
                cur = None
        if cur is not None:
            out.append(cur)
        for s in out:
            if s['quantity'] == q:
                s['worst'] = _round(s['worst'], nd)
    for s in out:
        s.pop('_x', None)
        s['start_m'], s['end_m'] = _round(s['start_m'], 4), _round(s['end_m'], 4)
    out.sort(key=lambda s: (s['start_m'], s['quantity']))
    return out


class RecordFile:
    """The record's file in ``directory``, rewritten atomically (a temporary file, fsync, rename):
    a reader or a crash never sees half a record, only the last complete one."""

    def __init__(self, directory, name: str):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.path = self.dir / name
        self.writes = 0

    def write(self, text: str) -> None:
        tmp = self.path.with_name(f'.{self.path.name}.tmp')
        with open(tmp, 'w') as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)
        self.writes += 1


def load(path) -> dict:
    """A record file as a dict; ValueError when it is not a weld record."""
    d = json.loads(Path(path).read_text())
    if not isinstance(d, dict) or d.get('format') != FORMAT:
        raise ValueError(f'{path}: not a weld record (format {d.get("format") if isinstance(d, dict) else None!r})')
    return d


def describe(d: dict) -> List[str]:
    """The lines an operator reads: the verdict, the heat input, every flagged stretch."""
    s = d.get('summary') or {}
    q = s.get('heat_input_kj_mm')
    lines = [f'weld record {d.get("name", "")}: {d["verdict"]} ({d.get("verdict_reason", "")})',
             f'  welded {s.get("length_m", 0):.4f} m, arc on {s.get("arc_on_s", 0):.2f} s, '
             f'{s.get("checked_mm", 0)} of {s.get("welded_mm", 0)} mm checked'
             + (f'; heat input {q["min"]:.3f} / {q["mean"]:.3f} / {q["max"]:.3f} kJ/mm (min/mean/max)'
                if q else '')]
    lines += [f'  flagged: {f["quantity"]} {f["start_m"]:.4f}-{f["end_m"]:.4f} m, worst {f["worst"]:g}'
              for f in d.get('flagged', ())]
    lines += [f'  arc restart: lost at {o["lost_at_m"]:.4f} m, re-struck at {o["restruck_at_m"]:.4f} m '
              f'({o["overlap_m"] * 1e3:.1f} mm welded twice)' for o in d.get('overlaps', ())]
    return lines


__all__ = ['FORMAT', 'VERSION', 'PASS', 'FLAGGED', 'INCOMPLETE', 'VERDICTS', 'OUTCOMES', 'COLUMNS',
           'heat_input_kj_mm', 'Procedure', 'StepSample', 'RecordBuilder', 'RecordFile', 'record_name',
           'flagged_stretches', 'load', 'describe']
