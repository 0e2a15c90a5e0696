"""``ros2 run wmm_sim weld_report BAG``: the weld records of a bag, rebuilt from its recorded topics.

The same builder as the supervisor's (:class:`wmm_control.weld_record.RecordBuilder`) is fed the same
steps: every /wmm/cycle message of the cycle (its stamp t_k, phase, v_r) with the /wmm/weld/state and
/wmm/tracking_error stamped t_k (what the lockstep supervisor stepped t_k on). The procedure, the goal's speed,
the record's name and the outcome come from the cycle's /wmm/weld/record announcement. For a lockstep
``make sim`` bag the rebuilt record equals the live one (``--compare FILE`` checks it: exit 1 if not).

Exit status: 0 written (and equal with --compare), 1 a difference or no record in the bag, 2 usage or an
unreadable bag.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from wmm_control import topics as T
from wmm_control import weld_record as wrec

NS = 1_000_000_000


def _stamp_ns(obj) -> int:
    st = obj.header.stamp
    return int(st.sec) * NS + int(st.nanosec)


class ReportError(RuntimeError):
    """A bag without the weld record asked for (the message says why)."""


def _prefix(reader) -> str:
    """The robot's namespace in the bag ('' or '/NAME'), from its weld-cycle topic."""
    for name in reader.topics:
        if name.endswith(T.CYCLE):
            return name[:-len(T.CYCLE)]
    raise ReportError(f'bag {reader.path} has no {T.CYCLE} topic: no weld cycle was recorded')


def records_from_bag(reader, cycle_id: Optional[int] = None) -> List[wrec.RecordBuilder]:
    """Every announced cycle's record (or cycle ``cycle_id``'s), rebuilt; ReportError if none."""
    ns = _prefix(reader)
    name = {k: ns + k for k in (T.CYCLE, T.WELD_STATE, T.TRACKING_ERROR, T.WELD_RECORD)}
    if name[T.WELD_RECORD] not in reader.topics:
        raise ReportError(f'bag {reader.path} has no {name[T.WELD_RECORD]}: the weld record was not announced '
                          f'(a supervisor without records, or the recorder missed it)')
    wanted = [n for n in name.values() if n in reader.topics]
    announced: Dict[int, object] = {}
    cycles: Dict[int, Dict[int, Tuple[str, float]]] = {}
    weld: Dict[int, Tuple[bool, float, float]] = {}
    errors: Dict[int, Tuple[float, float, float]] = {}
    for msg, obj in reader.decoded(wanted):
        topic = msg.topic
        if topic == name[T.CYCLE]:
            if obj.phase != 'idle':
                cycles.setdefault(int(obj.cycle_id), {}).setdefault(_stamp_ns(obj), (obj.phase, float(obj.v_r)))
        elif topic == name[T.WELD_STATE]:
            ok = bool(obj.valid)
            weld.setdefault(_stamp_ns(obj), (bool(obj.arc_established) and ok,
                                             float(obj.current) if ok else math.nan,
                                             float(obj.voltage) if ok else math.nan))
        elif topic == name[T.TRACKING_ERROR]:
            errors.setdefault(_stamp_ns(obj), (float(obj.e1), float(obj.e2), float(obj.e3)))
        elif topic == name[T.WELD_RECORD]:
            prev = announced.get(int(obj.cycle_id))
            if prev is None or obj.done or not prev.done:
                announced[int(obj.cycle_id)] = obj
    out = []
    nan3 = (math.nan, math.nan, math.nan)
    for cid in sorted(announced):
        if cycle_id is not None and cid != cycle_id:
            continue
        a = announced[cid]
        b = wrec.RecordBuilder(wrec.Procedure.from_dict(json.loads(a.procedure)), float(a.travel_speed),
                               json.loads(a.meta))
        for t_ns in sorted(cycles.get(cid, {})):
            phase, v_r = cycles[cid][t_ns]
            est, i, u = weld.get(t_ns, (False, math.nan, math.nan))
            e1, e2, e3 = errors.get(t_ns, nan3)
            b.add(wrec.StepSample(t_ns / NS, phase, v_r, est, i, u, e1, e2, e3))
        b.finish(a.outcome if a.done and a.outcome else None, a.reason if a.done else '')
        out.append(b)
    if not out:
        raise ReportError(f'bag {reader.path}: no weld record of cycle {cycle_id}' if cycle_id is not None
                          else f'bag {reader.path}: no weld record announced')
    return out


def compare(a: dict, b: dict) -> List[str]:
    """The keys (and first rows) where two records differ; [] when equal."""
    diffs = []
    for k in sorted(set(a) | set(b)):
        if k == 'rows':
            ra, rb = a.get('rows') or [], b.get('rows') or []
            if len(ra) != len(rb):
                diffs.append(f'rows: {len(ra)} against {len(rb)}')
            bad = [i for i, (x, y) in enumerate(zip(ra, rb)) if x != y]
            if bad:
                diffs.append(f'rows differ from row {bad[0]} ({len(bad)} rows): {ra[bad[0]]} against {rb[bad[0]]}')
        elif a.get(k) != b.get(k):
            diffs.append(f'{k}: {a.get(k)!r} against {b.get(k)!r}')
    return diffs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='weld_report', description='Rebuild the weld records of a bag from its '
                                 'recorded topics (the supervisor\'s builder).')
    ap.add_argument('bag', help='the bag directory')
    ap.add_argument('--cycle', type=int, default=None, metavar='N', help='only cycle N (default: every cycle)')
    ap.add_argument('--out', default='.', metavar='DIR', help='write weld_record_<cycle>.json here (default .)')
    ap.add_argument('--compare', default=None, metavar='FILE',
                    help='compare with a live record (exit 1 if they differ)')
    a = ap.parse_args(argv)
    from wmm_sim.bag import BagError, BagReader
    try:
        reader = BagReader(a.bag)
        builders = records_from_bag(reader, a.cycle)
    except (BagError, OSError) as exc:
        print(f'weld_report: {exc}', file=sys.stderr)
        return 2
    except ReportError as exc:
        print(f'weld_report: {exc}', file=sys.stderr)
        return 1
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    code = 0
    for b in builders:
        path = out / f'weld_record_{b.meta.get("cycle_id", 0)}.json'
        path.write_text(b.to_json())
        d = json.loads(path.read_text())
        for line in wrec.describe(d):
            print(line)
        print(f'  written: {path}')
        if a.compare:
            try:
                live = wrec.load(a.compare)
            except (OSError, ValueError) as exc:
                print(f'weld_report: {exc}', file=sys.stderr)
                return 2
            if live.get('cycle_id') != d.get('cycle_id'):
                continue
            diffs = compare(live, d)
            print(f'  compared with {a.compare}: ' + ('equal' if not diffs else 'DIFFERENT: ' + '; '.join(diffs[:5])))
            code = code or (1 if diffs else 0)
    return code


if __name__ == '__main__':
    sys.exit(main())
