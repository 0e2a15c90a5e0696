"""``robot_service``: what the wmm-robot systemd unit runs -- ``ros2 launch wmm_drivers robot.launch.py``
under a small supervisor that turns a dead node into a failed service (ROS-free).

``ros2 launch`` keeps running when one of its nodes dies, and exits 0 when it does stop (ros2/launch
#780), so systemd's ``Restart=on-failure`` would never see a failure. The supervisor passes every
line of the launch output through (to the journal) and watches for launch's own report of a process
ending (``process has died`` / ``process has finished cleanly``): then it stops the graph (SIGINT to
launch, which SIGINTs every node: the drivers command zero and close their ports) and exits 1, and
systemd restarts the whole graph after its back-off. SIGINT or SIGTERM to the supervisor (``systemctl
stop``) stops the graph the same way and exits 0. A graph that does not stop within ``--stop-timeout``
gets SIGTERM, then SIGKILL (the boards' watchdogs zero the motors in any case).

    robot_service [--stop-timeout S] [--launch-cmd CMD] [launch arguments, e.g. profile:=production]
"""
from __future__ import annotations

import argparse
import re
import shlex
import signal
import subprocess
import sys
import threading
from typing import List, Optional, Sequence, TextIO

LAUNCH = ['ros2', 'launch', 'wmm_drivers', 'robot.launch.py']
#: launch's line when one of its processes ends: "[ERROR] [base_driver-3]: process has died [pid 42, exit code 1, ...]"
PROCESS_END = re.compile(r'\[(?:ERROR|INFO|WARNING)\] \[([^\]]+)\]: process (?:has died|has finished cleanly)')


def _stop(child: subprocess.Popen, timeout: float, say) -> None:
    """SIGINT, then SIGTERM after ``timeout``, then SIGKILL after 5 s more."""
    for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 5.0), (signal.SIGKILL, None)):
        if child.poll() is not None:
            return
        try:
            child.send_signal(sig)
        except ProcessLookupError:
            return
        if wait is None:
            return
        try:
            child.wait(wait)
            return
        except subprocess.TimeoutExpired:
            say(f'robot_service: the robot graph did not stop within {wait:.0f} s after '
                f'{signal.Signals(sig).name}; escalating')


def supervise(cmd: Sequence[str], stop_timeout: float = 15.0, out: TextIO = sys.stdout) -> int:
    def say(text: str) -> None:
        out.write(text + '\n')
        out.flush()

    child = subprocess.Popen(list(cmd), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
    asked = threading.Event()       # systemctl stop / Ctrl-C
    died: List[str] = []
    stopper: Optional[threading.Thread] = None

    def start_stop():
        nonlocal stopper
        if stopper is None:
            stopper = threading.Thread(target=_stop, args=(child, stop_timeout, say), daemon=True)
            stopper.start()

    def on_signal(signum, frame):
        if not asked.is_set() and not died:
            say(f'robot_service: {signal.Signals(signum).name}: stopping the robot graph (motors to zero)')
        asked.set()
        start_stop()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    say(f'robot_service: starting: {shlex.join(cmd)}')
    try:
        for line in child.stdout:
            out.write(line)
            out.flush()
            m = PROCESS_END.search(line)
            if m and not asked.is_set() and not died:
                died.append(m.group(1))
                say(f'robot_service: {m.group(1)} ended: stopping the robot graph; exit 1 so that systemd restarts it')
                start_stop()
        rc = child.wait()
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    if stopper is not None:
        stopper.join()
    if died:
        return 1
    if asked.is_set():
        say('robot_service: stopped')
        return 0
    say(f'robot_service: the launch ended by itself (exit {rc}): failed')
    return rc or 1


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog='robot_service', description=__doc__.split('\n')[0])
    ap.add_argument('--stop-timeout', type=float, default=15.0,
                    help='SIGTERM the graph if it has not stopped this long after SIGINT [s]')
    ap.add_argument('--launch-cmd', default=shlex.join(LAUNCH), help='the launch command (tests)')
    a, launch_args = ap.parse_known_args(argv)
    bad = [x for x in launch_args if ':=' not in x]
    if bad:
        ap.error(f'launch arguments are name:=value, got {" ".join(bad)}')
    try:
        return supervise(shlex.split(a.launch_cmd) + launch_args, a.stop_timeout)
    except FileNotFoundError as exc:
        print(f'robot_service: cannot start the launch: {exc.strerror}: {exc.filename} (is ROS 2 sourced?)',
              file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
