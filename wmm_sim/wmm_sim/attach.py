"""What ``scripts/attach.sh`` needs to join a running ``make sim`` (issue 16, item 2). ROS-free.

``make sim`` runs its graph in a private network namespace (``scripts/localnet.sh``, ``unshare --net``)
on a private ROS_DOMAIN_ID: no ROS tool outside can see it. When it starts, ``run_sim`` writes
``<run>/attach.json``: the pid of the process that holds the namespace (run_sim itself), the inode of
that namespace, the domain id and whether the namespace is private. ``scripts/attach.sh COMMAND...``
reads it (``python -m wmm_sim.attach [--run DIR]``), checks that the run is still alive (the pid
exists and is still in that namespace: a reused pid is not taken for the run) and runs COMMAND with
``nsenter --net`` into the namespace, the run's domain and the loopback-only DDS profile. Nothing
leaves the machine: inside the namespace there is only loopback.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from datetime import datetime
from pathlib import Path
from typing import List, Optional, Sequence

RECORD = 'attach.json'
EXIT_NO_SIM = 3


class NoRunningSim(Exception):
    """No live ``make sim`` where we looked: one sentence for the user."""


def netns_id(pid: Optional[int] = None) -> str:
    """``net:[inode]`` of the network namespace of ``pid`` (default: this process); '' if unknown."""
    try:
        return os.readlink(f'/proc/{pid or "self"}/ns/net')
    except OSError:
        return ''


def make_record(run_dir: Path, domain: int, pid: Optional[int] = None, **extra) -> dict:
    pid = os.getpid() if pid is None else pid
    rec = {'pid': pid, 'ros_domain_id': int(domain), 'netns': netns_id(pid),
           'private_netns': os.environ.get('WMM_IN_LOCALNET') == '1',
           'started': datetime.now().isoformat(timespec='seconds'), 'run_dir': str(Path(run_dir).resolve())}
    rec.update(extra)
    return rec


def write_record(run_dir: Path, domain: int, **extra) -> Path:
    path = Path(run_dir) / RECORD
    tmp = path.with_suffix('.tmp')
    tmp.write_text(json.dumps(make_record(run_dir, domain, **extra), indent=2) + '\n')
    os.replace(tmp, path)            # a reader never sees half a record
    return path


def update_record(run_dir: Path, **fields) -> None:
    path = Path(run_dir) / RECORD
    rec = json.loads(path.read_text())
    rec.update(fields)
    tmp = path.with_suffix('.tmp')
    tmp.write_text(json.dumps(rec, indent=2) + '\n')
    os.replace(tmp, path)


def read_record(run_dir: Path) -> dict:
    path = Path(run_dir) / RECORD
    try:
        rec = json.loads(path.read_text())
    except FileNotFoundError:
        raise NoRunningSim(f'{run_dir} has no {RECORD}: not a `make sim` run folder (or a run from before '
                           'attach existed)') from None
    except (OSError, ValueError) as exc:
        raise NoRunningSim(f'{path} is unreadable: {exc}') from None
    if not isinstance(rec, dict) or not isinstance(rec.get('pid'), int) or not isinstance(rec.get('ros_domain_id'), int):
        raise NoRunningSim(f'{path} is not an attach record (pid, ros_domain_id missing)')
    return rec


def alive_reason(rec: dict) -> Optional[str]:
    """None if the run of ``rec`` is running; else why not (one clause)."""
    pid = rec['pid']
    if not os.path.exists(f'/proc/{pid}'):
        return f'its process (pid {pid}) is gone'
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (OSError, IndexError):
        state = '?'
    if state == 'Z':
        return f'its process (pid {pid}) has exited'
    if rec.get('netns') and netns_id(pid) and netns_id(pid) != rec['netns']:
        return f'pid {pid} is now another process (not in the run\'s network namespace)'
    return None


def find_run(run: Optional[str], runs_dir: Path) -> dict:
    """The record of ``run`` (a run folder) if it is running, else of the most recent running run under
    ``runs_dir``; :class:`NoRunningSim` with the reason otherwise."""
    if run:
        rec = read_record(Path(run))
        why = alive_reason(rec)
        if why:
            raise NoRunningSim(f'the make sim of {run} is not running: {why}')
        return rec
    candidates = []
    for path in Path(runs_dir).glob(f'*/{RECORD}'):
        if path.parent.is_symlink():
            continue                 # runs/latest: its target is listed too
        try:
            candidates.append((path.stat().st_mtime, path.parent))
        except OSError:
            pass
    if not candidates:
        raise NoRunningSim(f'no make sim is running (no run with an {RECORD} under {runs_dir}); start one with '
                           '`make sim ARGS=--realtime`')
    latest_why = None
    for _, d in sorted(candidates, reverse=True):
        try:
            rec = read_record(d)
        except NoRunningSim:
            continue
        why = alive_reason(rec)
        if why is None:
            return rec
        latest_why = latest_why or f'the latest run {d} ended: {why}'
    raise NoRunningSim(f'no make sim is running ({latest_why})')


def shell_exports(rec: dict) -> List[str]:
    """``export`` lines for the attached command: the run's domain, the loopback-only DDS profile, and
    WMM_IN_LOCALNET=1 (a repo script inside must not make a namespace of its own)."""
    from wmm_sim.dds_isolation import local_dds_env
    env = dict(local_dds_env(rec['ros_domain_id']))
    env['ROS_DOMAIN_ID'] = str(rec['ros_domain_id'])
    env['WMM_IN_LOCALNET'] = '1' if rec.get('private_netns') else os.environ.get('WMM_IN_LOCALNET', '0')
    env['WMM_ATTACH_PID'] = str(rec['pid'])
    env['WMM_ATTACH_NETNS'] = '1' if rec.get('private_netns') else '0'
    env['WMM_ATTACH_RUN'] = str(rec.get('run_dir', ''))
    return [f'export {k}={shlex.quote(str(v))}' for k, v in sorted(env.items())]


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m wmm_sim.attach',
                                 description='Shell exports to join a running make sim (scripts/attach.sh).')
    ap.add_argument('--run', default=None, metavar='DIR', help='a run folder (default: the most recent running)')
    ap.add_argument('--runs-dir', default='runs', metavar='DIR', help='where make sim writes its runs')
    a = ap.parse_args(argv)
    try:
        rec = find_run(a.run, Path(a.runs_dir))
    except NoRunningSim as exc:
        print(f'attach: {exc}', file=sys.stderr)
        return EXIT_NO_SIM
    print('\n'.join(shell_exports(rec)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
