"""Why a board's serial port cannot be opened, in words an operator can act on (ROS-free, stdlib only).

The drivers (``serial_link._open_serial``) and the pre-flight check (``ros2 run wmm_drivers check``)
append :func:`open_error_hint` to the operating-system error:

* no such device: a ``/dev/wmm_*`` name is made by the udev rule -> is the rule installed
  (``ros2 run wmm_drivers install_udev``)? is a board with that USB id connected (cable, power)?
  is the symlink dangling (board unplugged)?
* permission denied: the device's owner, group and mode, and whether the user is in that group
  (``sudo usermod -aG dialout USER``, then log in again) or is in it but this session is not.
* busy / locked: another process (a driver, the wmm-robot service) has the port open; the process
  holding the drivers' lock (``flock``, listed in ``/proc/locks``) is named with its pid.

The USB identities are :data:`USB_IDS` (the table in doc/protocol.md, "USB identity", and the rules
in ``udev/99-wmm.rules``; a test keeps the three equal).
"""
from __future__ import annotations

import errno as E
import grp
import os
import pwd
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, List, Optional, Sequence

RULES_NAME = '99-wmm.rules'
RULES_DIRS = ('/etc/udev/rules.d', '/run/udev/rules.d', '/usr/local/lib/udev/rules.d',
              '/usr/lib/udev/rules.d', '/lib/udev/rules.d')
GROUP = 'dialout'
SYS_USB = '/sys/bus/usb/devices'


@dataclass(frozen=True)
class UsbId:
    symlink: str         # /dev/wmm_*
    vendor: str          # idVendor, 4 hex digits
    product: str         # idProduct
    serial_prefix: str   # iSerial starts with this
    interface: str       # USB interface number (2 hex digits)
    board: str           # protocol.BOARD_NAMES wording


USB_IDS = (
    UsbId('/dev/wmm_touch', '1209', '57a1', 'WMM-TS-', '00', 'touch-sensor board'),
    UsbId('/dev/wmm_arm_joints', '1209', '57a2', 'WMM-ARM-', '00', 'arm board (joint sensors)'),
    UsbId('/dev/wmm_arm_motors', '1209', '57a2', 'WMM-ARM-', '01', 'arm board (joint motors)'),
    UsbId('/dev/wmm_base', '1209', '57a4', 'WMM-BASE-', '00', 'base board'),
    UsbId('/dev/wmm_weld', '1209', '57a5', 'WMM-WELD-', '00', 'weld board (power source I/O)'),
)
BY_SYMLINK = {u.symlink: u for u in USB_IDS}
INSTALL_UDEV = 'ros2 run wmm_drivers install_udev'


def installed_rules(rules_dirs: Sequence[str] = RULES_DIRS) -> Optional[Path]:
    """The installed rules file that makes the /dev/wmm_* names, or None."""
    for d in rules_dirs:
        p = Path(d) / RULES_NAME
        if p.is_file():
            return p
        try:
            for q in sorted(Path(d).glob('*.rules')):
                if 'wmm_base' in q.read_text(errors='replace'):
                    return q
        except OSError:
            continue
    return None


def connected_usb(sys_usb: str = SYS_USB) -> List[tuple]:
    """(idVendor, idProduct, serial) of every USB device the kernel lists."""
    out = []
    try:
        entries = sorted(os.listdir(sys_usb))
    except OSError:
        return out
    for name in entries:
        d = Path(sys_usb) / name
        try:
            vendor = (d / 'idVendor').read_text().strip()
            product = (d / 'idProduct').read_text().strip()
        except OSError:
            continue
        try:
            serial = (d / 'serial').read_text().strip()
        except OSError:
            serial = ''
        out.append((vendor, product, serial))
    return out


def _user() -> str:
    """The user this process runs as (the invoking user under sudo)."""
    if os.getuid() == 0 and os.environ.get('SUDO_USER'):
        return os.environ['SUDO_USER']
    try:
        return pwd.getpwuid(os.getuid()).pw_name
    except KeyError:
        return str(os.getuid())


def _missing_hint(port: str, rules_dirs: Sequence[str], sys_usb: str) -> str:
    if os.path.islink(port):
        return (f'{port} points to {os.readlink(port)}, which is gone: the board was unplugged or lost power; '
                f'check its USB cable and power')
    uid = BY_SYMLINK.get(port)
    if uid is None:      # not a udev name: the operating system's words say it all
        return ''
    rules = installed_rules(rules_dirs)
    if rules is None:
        return f'no udev rule creates {port}: install the WMM rules with `{INSTALL_UDEV}`'
    present = [s for v, p, s in connected_usb(sys_usb) if (v, p) == (uid.vendor, uid.product)]
    if present:
        return (f'a {uid.board} is connected (USB {uid.vendor}:{uid.product}, serial {present[0] or "?"}) but '
                f'{port} was not created: reload the rules (sudo udevadm control --reload-rules && sudo '
                f'udevadm trigger) or re-plug the board')
    return (f'the udev rule is installed ({rules}) but no {uid.board} (USB {uid.vendor}:{uid.product}) is '
            f'connected: check its USB cable and power')


def _permission_hint(port: str, user: Optional[str], groups: Optional[Iterable[int]]) -> str:
    real = os.path.realpath(port)
    try:
        st = os.stat(real)
    except OSError:
        return 'permission denied'
    mode = stat.S_IMODE(st.st_mode)
    try:
        group = grp.getgrgid(st.st_gid).gr_name
    except KeyError:
        group = str(st.st_gid)
    try:
        owner = pwd.getpwuid(st.st_uid).pw_name
    except KeyError:
        owner = str(st.st_uid)
    where = f'{real} is {owner}:{group} {mode:04o}'
    user = user or _user()
    session = set(os.getgroups() if groups is None else groups)
    if groups is None:
        session.add(os.getgid())
    if mode & 0o060 != 0o060:
        return (f'{where}, no group read/write: the WMM udev rule (GROUP="{GROUP}", MODE="0660") is not '
                f'applied: `{INSTALL_UDEV}`, then re-plug the board')
    if st.st_gid in session:
        return f'{where} and the session is in {group}: another security layer denies access'
    try:
        members = grp.getgrgid(st.st_gid).gr_mem
    except KeyError:
        members = []
    if user in members:
        return (f'{where}; user {user} is in the group {group} but this session is not: log out and in '
                f'again (or reboot)')
    return (f'{where}; user {user} is not in the group {group}: sudo usermod -aG {group} {user}, then log '
            f'out and in again')


def lock_holders(port: str, locks: str = '/proc/locks', proc: str = '/proc') -> List[tuple]:
    """(pid, program) of every process holding a lock on ``port``'s device (the drivers ``flock`` it)."""
    try:
        st = os.stat(port)
        table = Path(locks).read_text()
    except OSError:
        return []
    dev = f'{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}'
    out = []
    for line in table.splitlines():
        f = line.split()
        # '1: FLOCK  ADVISORY  WRITE 1234 00:19:5 0 EOF' (blocked waiters carry '->' and are skipped)
        if len(f) >= 6 and f[1] != '->' and f[5] == dev and f[4].isdigit():
            pid = int(f[4])
            out.append((pid, _program(pid, proc)))
    return sorted(set(out))


def _program(pid: int, proc: str = '/proc') -> str:
    """The program a process runs: the script, not its interpreter ('touch_sensor_driver', not 'python3')."""
    try:
        argv = Path(proc, str(pid), 'cmdline').read_bytes().split(b'\0')
    except OSError:
        return '?'
    names = [os.path.basename(a.decode(errors='replace')) for a in argv if a]
    if len(names) > 1 and names[0].startswith('python') and not names[1].startswith('-'):
        return names[1]
    return names[0] if names else '?'


def open_error_hint(port: str, err: Optional[int], *, user: Optional[str] = None,
                    groups: Optional[Iterable[int]] = None, rules_dirs: Sequence[str] = RULES_DIRS,
                    sys_usb: str = SYS_USB) -> str:
    """What to do about ``err`` (an errno) from opening ``port``; '' when there is nothing to add."""
    if err in (E.ENOENT, E.ENODEV, E.ENXIO):
        return _missing_hint(port, rules_dirs, sys_usb)
    if err in (E.EACCES, E.EPERM):
        return _permission_hint(port, user, groups)
    if err in (E.EBUSY, E.EAGAIN):
        what = '(a running driver or the wmm-robot service: sudo systemctl stop wmm-robot)'
        holders = lock_holders(port)
        if holders:
            who = ', '.join(f'pid {pid} ({prog})' for pid, prog in holders)
            return f'{who} {"holds" if len(holders) == 1 else "hold"} it: stop that process {what}'
        return f'another process has the port open {what}'
    return ''
