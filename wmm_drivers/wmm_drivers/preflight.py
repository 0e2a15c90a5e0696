"""Pre-flight check of the robot PC: ``ros2 run wmm_drivers check`` (ROS-free: no node, no DDS).

For each board of the robot config (``config/robot.yaml``: port, baud, timeouts of each driver)::

    port present   the device (the udev symlink) exists
    permissions    this user may read and write it
    handshake      the board answers HelloRequest, and is the board the port is configured for
    firmware       firmware version; protocol version = the drivers'
    watchdog       motor boards: a motor watchdog is reported (watchdog_ms > 0, <= 1 s) and the
                   outputs are held at zero (flags.WATCHDOG) while no command comes
    sample rate    the stream, enabled for --sample-time s, arrives at the advertised rate (within
                   20 %) and fast enough for the driver's stale_timeout_s

A failed step skips the board's later steps; every failure says why and what to do (missing udev
rule or group: :mod:`wmm_drivers.port_diagnosis`). No command is ever sent: the motors stay at zero.
Exit 0 only if every board passed (the robot can run), 1 otherwise, 2 on bad arguments. The ports
are opened exclusively, as the drivers do: stop the robot first (``sudo systemctl stop wmm-robot``).
"""
from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

from wmm_control import topics
from wmm_drivers import protocol as P
from wmm_drivers.port_diagnosis import open_error_hint
from wmm_drivers.serial_link import BoardLink, LinkError

BOARDS: Tuple[Tuple[P.BoardKind, str, str], ...] = (
    (P.BoardKind.TOUCH, topics.TOUCH_SENSOR_DRIVER, '/dev/wmm_touch'),
    (P.BoardKind.ARM_JOINTS, topics.JOINT_SENSOR_DRIVER, '/dev/wmm_arm_joints'),
    (P.BoardKind.ARM_MOTORS, topics.ARM_DRIVER, '/dev/wmm_arm_motors'),
    (P.BoardKind.BASE, topics.BASE_DRIVER, '/dev/wmm_base'),
)
STEPS = ('port present', 'permissions', 'handshake', 'firmware', 'watchdog', 'sample rate')
MAX_WATCHDOG_MS = 1000
RATE_TOLERANCE = 0.2


@dataclass
class BoardConfig:
    kind: P.BoardKind
    node: str
    port: str
    baud: int = 115200
    hello_timeout_s: float = 1.0
    stale_timeout_s: float = 0.1


@dataclass
class BoardReport:
    config: BoardConfig
    steps: List[Tuple[str, str, str]] = field(default_factory=list)    # (step, ok|FAIL|skip, detail)

    @property
    def ok(self) -> bool:
        return all(status == 'ok' for _, status, _ in self.steps) and len(self.steps) == len(STEPS)

    def add(self, step: str, ok: bool, detail: str) -> bool:
        self.steps.append((step, 'ok' if ok else 'FAIL', detail))
        return ok

    def skip_rest(self) -> None:
        done = {s for s, _, _ in self.steps}
        self.steps += [(s, 'skip', 'after the failure above') for s in STEPS if s not in done]

    def failures(self) -> List[str]:
        return [f'{s}: {d}' for s, st, d in self.steps if st == 'FAIL']


def load_config(path: Optional[str]) -> Dict[str, dict]:
    """The drivers' ros__parameters by node name from a robot config file (default robot.yaml)."""
    import yaml
    if path is None:
        from wmm_drivers.robot_graph import config_path
        path = str(config_path())
    with open(path) as f:
        data = yaml.safe_load(f) or {}
    return {k: (v or {}).get('ros__parameters', {}) for k, v in data.items() if isinstance(v, dict)}


def board_configs(config: Dict[str, dict], ports: Dict[str, str]) -> List[BoardConfig]:
    out = []
    for kind, node, default_port in BOARDS:
        prm = config.get(node, {})
        key = kind.name.lower()
        out.append(BoardConfig(kind, node, ports.get(key, ports.get(node, prm.get('port', default_port))),
                               int(prm.get('baud', 115200)), float(prm.get('hello_timeout_s', 1.0)),
                               float(prm.get('stale_timeout_s', 0.1))))
    return out


class _Collector:
    def __init__(self, kind: P.BoardKind):
        self.kind = kind
        self.samples: List[Tuple[float, P.Message]] = []
        self.cond = threading.Condition()

    def __call__(self, msg: P.Message) -> None:
        if isinstance(msg, P.SAMPLE_TYPE[self.kind]):
            with self.cond:
                self.samples.append((time.monotonic(), msg))
                self.cond.notify_all()

    def wait_for(self, n: int, deadline: float) -> None:
        with self.cond:
            while len(self.samples) < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    return
                self.cond.wait(left)


def check_board(cfg: BoardConfig, sample_time: float = 1.0) -> BoardReport:
    rep = BoardReport(cfg)
    name = P.BOARD_NAMES[cfg.kind]
    port = cfg.port
    # port present (a directory on the way we may not search: present, but a permission failure)
    import errno
    try:
        os.stat(port)
        searchable = True
    except FileNotFoundError:
        hint = open_error_hint(port, errno.ENOENT)
        rep.add('port present', False, f'{port} does not exist' + (f': {hint}' if hint else ''))
        rep.skip_rest()
        return rep
    except PermissionError:
        searchable = False
    real = os.path.realpath(port)
    rep.add('port present', True, port + (f' -> {real}' if real != port else ''))
    # permissions
    if not searchable:
        rep.add('permissions', False, f'permission denied: this user may not look into the directories of {port}')
        rep.skip_rest()
        return rep
    if not os.access(port, os.R_OK | os.W_OK):
        rep.add('permissions', False, f'permission denied: {open_error_hint(port, errno.EACCES)}')
        rep.skip_rest()
        return rep
    st = os.stat(real)
    rep.add('permissions', True, f'read/write (mode {st.st_mode & 0o777:04o})')
    # handshake
    coll = _Collector(cfg.kind)
    link = BoardLink(port, cfg.baud, cfg.kind, hello_timeout=cfg.hello_timeout_s, on_message=coll)
    t0 = time.monotonic()
    try:
        try:
            hello = link.connect()
        except LinkError as exc:
            if exc.hello is not None and exc.hello.board == cfg.kind:
                h = exc.hello
                rep.add('handshake', True, f'{name} answered (serial {h.serial_number})')
                rep.add('firmware', False, f'firmware {h.fw_major}.{h.fw_minor}.{h.fw_patch}: {exc}')
            else:
                rep.add('handshake', False, str(exc))
            rep.skip_rest()
            return rep
        rep.add('handshake', True, f'{name} answered in {time.monotonic() - t0:.2f} s (serial {hello.serial_number})')
        rep.add('firmware', True, f'{hello.fw_major}.{hello.fw_minor}.{hello.fw_patch}, protocol '
                                  f'{hello.protocol_version}')
        motors = cfg.kind in P.COMMAND_TYPE
        if motors and not 0 < hello.watchdog_ms <= MAX_WATCHDOG_MS:
            rep.add('watchdog', False, (
                f'the {name} reports no motor watchdog (watchdog_ms {hello.watchdog_ms})' if hello.watchdog_ms == 0
                else f'the {name} motor watchdog is {hello.watchdog_ms} ms, more than {MAX_WATCHDOG_MS} ms')
                + ': its firmware must zero the motors when commands stop (protocol.md, Firmware rule 1)')
            rep.skip_rest()
            return rep
        # stream: the rate, and for motor boards the outputs held at zero without commands
        link.start()
        link.set_streaming(True)
        want = max(5, int(hello.sample_rate_hz * sample_time))
        t_start = time.monotonic()
        coll.wait_for(want, t_start + 2 * sample_time + 0.5)
        link.set_streaming(False)
        samples = list(coll.samples)
        if motors:
            settle = t_start + hello.watchdog_ms * 1e-3
            late = [m for t, m in samples if t >= settle]
            if late and any(not (m.flags & P.FLAG_WATCHDOG) for m in late):
                rep.add('watchdog', False, f'{hello.watchdog_ms} ms reported, but the outputs are not held at '
                                           f'zero without commands (flags.WATCHDOG clear)')
                rep.skip_rest()
                return rep
            rep.add('watchdog', True, f'{hello.watchdog_ms} ms' + (', outputs at zero without commands' if late else ''))
        else:
            rep.add('watchdog', True, 'none needed (sensor board)')
        _rate_step(rep, hello, samples, cfg)
        return rep
    finally:
        link.close()


def _rate_step(rep: BoardReport, hello: P.Hello, samples, cfg: BoardConfig) -> None:
    adv = hello.sample_rate_hz
    if len(samples) < 3:
        rep.add('sample rate', False, f'{len(samples)} samples came after StreamControl(1) ({adv} Hz advertised): '
                                      f'the board does not stream')
        return
    t = [m.device_time_us for _, m in samples]
    span = ((t[-1] - t[0]) & 0xFFFFFFFF) * 1e-6
    measured = (len(t) - 1) / span if span > 0 else float('inf')
    ok = adv > 0 and abs(measured - adv) <= RATE_TOLERANCE * adv
    detail = f'{measured:.1f} Hz measured over {len(t)} samples ({adv} Hz advertised)'
    if ok and 2.0 / measured > cfg.stale_timeout_s:
        ok = False
        detail += f': too slow for the driver\'s stale_timeout_s {cfg.stale_timeout_s} s'
    elif not ok:
        detail += ': off by more than 20 %'
    rep.add('sample rate', ok, detail)


def format_report(reports: Sequence[BoardReport]) -> str:
    lines = []
    for rep in reports:
        c = rep.config
        lines.append(f'{P.BOARD_NAMES[c.kind]} ({c.node}, {c.port}): {"ok" if rep.ok else "FAIL"}')
        for step, status, detail in rep.steps:
            lines.append(f'  {step:<13} {status:<4} {detail}')
    bad = [r for r in reports if not r.ok]
    if bad:
        lines.append(f'check: the robot cannot run: {len(bad)} of {len(reports)} boards failed ('
                     + '; '.join(f'{P.BOARD_NAMES[r.config.kind]}: {r.failures()[0]}' for r in bad) + ')')
    else:
        lines.append(f'check: ready: all {len(reports)} boards passed')
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog='ros2 run wmm_drivers check', description=__doc__.split('\n')[0])
    ap.add_argument('--config', help='robot config (default: the installed config/robot.yaml)')
    ap.add_argument('--port', action='append', default=[], metavar='BOARD=PATH',
                    help='override a port: touch, arm_joints, arm_motors, base (or the driver node name)')
    ap.add_argument('--only', action='append', default=[], metavar='BOARD', help='check only these boards')
    ap.add_argument('--sample-time', type=float, default=1.0, help='stream measured for this long [s]')
    a = ap.parse_args(argv)
    ports = {}
    for item in a.port:
        key, sep, path = item.partition('=')
        if not sep or not path:
            ap.error(f'--port {item!r}: expected BOARD=PATH')
        ports[key] = path
    if not 0.05 <= a.sample_time <= 60:
        ap.error('--sample-time must be in 0.05..60 s')
    try:
        cfgs = board_configs(load_config(a.config), ports)
    except (OSError, ValueError) as exc:
        print(f'check: cannot read the robot config: {exc}', file=sys.stderr)
        return 2
    known = {c.kind.name.lower() for c in cfgs} | {c.node for c in cfgs}
    for k in list(ports) + a.only:
        if k not in known:
            ap.error(f'unknown board {k!r}; known: {", ".join(sorted(known))}')
    if a.only:
        cfgs = [c for c in cfgs if c.kind.name.lower() in a.only or c.node in a.only]
    reports = [check_board(c, a.sample_time) for c in cfgs]
    print(format_report(reports), flush=True)
    return 0 if all(r.ok for r in reports) else 1


if __name__ == '__main__':
    sys.exit(main())
