"""The operator client's command line and output (``ros2 run wmm_control weld``), ROS-free and unit-tested.

- ``--speed``: a travel speed with its unit, ``7.5mm/s``, ``0.0075m/s`` or a bare ``0.0075`` (m/s).
  Omitted: the goal carries 0 and the supervisor takes the speed of the schedule (its
  ``travel_speed``, 0 there = the control profile's v_R); the schedule's ``max_travel_speed`` is
  checked by the supervisor (the robot's schedule file is the one that counts). A value above the
  largest speed a schedule may allow (:data:`MAX_SPEED`) is refused here with a hint: a bare ``7.5`` is
  7.5 m/s, almost surely meant as 7.5 mm/s.
- ``--length`` [m]: distance to weld along the seam, 0 (default) = until the seam ends.
- ``--schedule NAME``: the weld schedule (default ``default``).
- ``--namespace NAME``: the robot whose supervisor to reach (``/NAME/wmm/weld``); the same as
  ``--ros-args -r __ns:=/NAME``.
- ``--timeout S``: how long to wait for the action server (exit 3 without one).

A bad value is one line on stderr and exit 2 (:class:`UsageError` carries the line).
"""
from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass
from typing import Optional, Sequence

from wmm_control.weld_cycle import PHASES as _CYCLE_PHASES
from wmm_control.weld_schedule import DEFAULT_NAME, SCHEDULE_SPECS

PROG = 'weld'
EXIT_COMPLETED, EXIT_FAILED, EXIT_USAGE, EXIT_NO_SERVER = 0, 1, 2, 3
# the largest travel speed any schedule may allow (the range of max_travel_speed) [m/s]
MAX_SPEED = SCHEDULE_SPECS['max_travel_speed'].max
_UNITS = {'mm/s': 1e-3, 'm/s': 1.0, '': 1.0}
_SPEED = re.compile(r'^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(mm/s|m/s)?\s*$')
_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')


class UsageError(ValueError):
    """A bad command line: ``str()`` is the one line to print."""


def parse_speed(text: str) -> float:
    """``'7.5mm/s'``, ``'0.0075m/s'`` or ``'0.0075'`` -> 0.0075 [m/s]; UsageError otherwise."""
    m = _SPEED.match(text or '')
    if not m:
        raise UsageError(f'--speed {text!r}: not a speed (write 7.5mm/s, 0.0075m/s or 0.0075 for m/s)')
    value = float(m.group(1)) * _UNITS[m.group(2) or '']
    if not math.isfinite(value) or value <= 0.0:
        raise UsageError(f'--speed {text!r}: must be > 0 (omit --speed for the schedule\'s speed)')
    if value > MAX_SPEED:
        hint = f' (did you mean {m.group(1)}mm/s?)' if not m.group(2) or m.group(2) == 'm/s' else ''
        raise UsageError(f'--speed {text!r}: {value:g} m/s is above the largest travel speed a schedule '
                         f'allows ({MAX_SPEED * 1e3:g} mm/s){hint}')
    return value


def parse_length(text: str) -> float:
    """A length in m, >= 0 (0 = until the seam ends); an optional ``m`` or ``mm`` unit."""
    m = re.match(r'^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(mm|m)?\s*$', text or '')
    if not m:
        raise UsageError(f'--length {text!r}: not a length in m (0 = until the seam ends)')
    value = float(m.group(1)) * (1e-3 if m.group(2) == 'mm' else 1.0)
    if not math.isfinite(value) or value < 0.0:
        raise UsageError(f'--length {text!r}: must be >= 0 m (0 = until the seam ends)')
    return value


def parse_namespace(text: str) -> str:
    """``robot1`` or ``/robot1`` (or ``/a/b``) -> ``/robot1``; UsageError for a name ROS refuses."""
    parts = [p for p in (text or '').strip('/').split('/')]
    if not text or not all(_NAME.match(p) for p in parts):
        raise UsageError(f'--namespace {text!r}: not a ROS namespace (letters, digits, _; e.g. robot1)')
    return '/' + '/'.join(parts)


@dataclass(frozen=True)
class Options:
    speed: float            # [m/s], 0 = the schedule's
    length: float           # [m],   0 = until the seam ends
    schedule: str
    namespace: Optional[str]
    timeout: float          # [s] to wait for the action server
    progress: Optional[bool]  # True bar, False lines, None = a bar on a TTY


class _Parser(argparse.ArgumentParser):
    def error(self, message):          # argparse would print the usage too: one line instead
        raise UsageError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description='Weld one seam through the weld supervisor (the Weld action); '
                'Ctrl-C is a controlled stop. Exit 0 COMPLETED, 1 aborted/cancelled/rejected, 2 usage, '
                '3 no action server within --timeout.')
    p.add_argument('--speed', default=None, metavar='V',
                   help='travel speed: 7.5mm/s, 0.0075m/s or 0.0075 (m/s); default: the schedule\'s')
    p.add_argument('--length', default='0', metavar='M',
                   help='distance to weld along the seam [m] (0 = until the seam ends; default 0)')
    p.add_argument('--schedule', default=DEFAULT_NAME, metavar='NAME',
                   help='weld schedule (default %(default)s)')
    p.add_argument('--namespace', default=None, metavar='NAME',
                   help='the robot: reach /NAME/wmm/weld (same as --ros-args -r __ns:=/NAME)')
    p.add_argument('--timeout', default='10', metavar='S',
                   help='seconds to wait for the action server (default 10; exit 3 without one)')
    bar = p.add_mutually_exclusive_group()
    bar.add_argument('--bar', dest='progress', action='store_const', const=True, default=None,
                     help='a progress bar even when stdout is not a terminal')
    bar.add_argument('--lines', dest='progress', action='store_const', const=False,
                     help='plain progress lines even on a terminal')
    return p


def parse_args(argv: Sequence[str]) -> Options:
    """The options of ``argv`` (ROS arguments already removed, no program name); UsageError if bad."""
    o = build_parser().parse_args(list(argv))
    if o.schedule and not _NAME.match(o.schedule):
        raise UsageError(f'--schedule {o.schedule!r}: not a schedule name')
    try:
        timeout = float(o.timeout)
    except ValueError:
        timeout = math.nan
    if not (math.isfinite(timeout) and timeout > 0):
        raise UsageError(f'--timeout {o.timeout!r}: must be a number of seconds > 0')
    return Options(speed=parse_speed(o.speed) if o.speed is not None else 0.0,
                   length=parse_length(o.length), schedule=o.schedule,
                   namespace=parse_namespace(o.namespace) if o.namespace is not None else None,
                   timeout=timeout, progress=o.progress)


# --- output (feedback/result objects with the Weld action's field names) -------------------------
OUTCOMES = {0: 'COMPLETED', 1: 'CANCELLED', 2: 'ABORTED'}
PHASES = _CYCLE_PHASES[_CYCLE_PHASES.index('checks'):]     # the phases a goal runs through


def progress_text(fb, length: float) -> str:
    """One feedback as text: phase, distance (of the goal's length), speed, e1/e2 [mm], e3 [mrad], arc."""
    dist = f'{fb.distance:.4f}' + (f'/{length:.4f}' if length > 0 else '') + ' m'
    return (f'{fb.phase:<11} {dist}  {fb.travel_speed * 1e3:5.2f} mm/s  e1 {fb.e1 * 1e3:+7.3f} mm  '
            f'e2 {fb.e2 * 1e3:+7.3f} mm  e3 {fb.e3 * 1e3:+7.2f} mrad  arc {"ON " if fb.arc_on else "off"}')


def progress_bar(fb, length: float, width: int = 24) -> str:
    """The TTY bar: the fraction of the length welded (of the phases when the length is the seam's)."""
    if length > 0:
        frac = min(1.0, max(0.0, fb.distance / length))
    else:
        frac = (PHASES.index(fb.phase) / (len(PHASES) - 1)) if fb.phase in PHASES else 0.0
    n = int(round(frac * width))
    return f'[{"#" * n}{"." * (width - n)}] {frac * 100:3.0f}% ' + progress_text(fb, length)


def record_lines(result, info=None) -> list:
    """The weld record's lines: the verdict and mean heat input of the result, and every flagged stretch of
    the record's announcement ``info`` (a WeldRecordInfo; None: not received, the result's summary only)."""
    lines = [f'weld record {result.record or "(not written)"}: {result.verdict}, mean heat input '
             f'{result.heat_input_mean:.3f} kJ/mm']
    if info is None:
        if result.verdict == 'FLAGGED':
            lines.append('  (the flagged stretches are in the record; its announcement did not arrive)')
        return lines
    for q, a, b, w in zip(info.flagged_quantity, info.flagged_start_m, info.flagged_end_m, info.flagged_worst):
        lines.append(f'  flagged: {q} from {a:.4f} m to {b:.4f} m, worst {w:g}')
    if info.path:
        lines.append(f'  record: {info.path}')
    return lines


def result_text(result) -> str:
    """The result as one line: outcome, reason, distance, duration, e2_rms, and the arc restarts (where
    the arc was lost and struck again) when there were any."""
    name = OUTCOMES.get(result.outcome, f'outcome {result.outcome}')
    restarts = ''
    n = int(getattr(result, 'restarts', 0) or 0)
    if n:
        zones = ', '.join(f'lost at {a:.4f} m, re-struck at {b:.4f} m' for a, b in
                          zip(getattr(result, 'restart_lost_at', ()), getattr(result, 'restart_restruck_at', ())))
        restarts = f'; {n} arc restart{"s" if n != 1 else ""}' + (f': {zones}' if zones else '')
    return (f'{name}: {result.reason or "-"} (welded {result.distance:.4f} m in {result.duration:.2f} s, '
            f'e2_rms {result.e2_rms * 1e3:.3f} mm{restarts})')
