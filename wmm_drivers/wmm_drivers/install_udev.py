"""``ros2 run wmm_drivers install_udev``: install the WMM udev rules and give the robot user the group.

Steps (each printed; ``--dry-run`` only prints them, ``--prefix DIR`` writes under DIR and runs nothing):

1. copy ``udev/99-wmm.rules`` (share/wmm_drivers/udev) to ``/etc/udev/rules.d/99-wmm.rules``;
2. ``udevadm control --reload-rules`` and ``udevadm trigger --subsystem-match=tty --action=add``, so
   boards already plugged in get their ``/dev/wmm_*`` names now;
3. if the robot user (``--user``, default: the invoking user) is not in the group ``dialout``:
   ``usermod -aG dialout USER`` (then log out and in again: the group counts from the next login).

``--uninstall`` removes the rules file and reloads udev (the group membership is left alone).
Root steps go through ``sudo`` when not run as root.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional, Sequence

from wmm_drivers.port_diagnosis import GROUP, RULES_NAME
from wmm_drivers.sysinstall import Installer, InstallError, invoking_user, user_groups

RULES_DEST = f'/etc/udev/rules.d/{RULES_NAME}'


def rules_path() -> Path:
    """The shipped rules: the source tree's (symlink install) or the installed share copy."""
    candidate = Path(__file__).resolve().parents[1] / 'udev' / RULES_NAME
    if candidate.is_file():
        return candidate
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('wmm_drivers')) / 'udev' / RULES_NAME


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog='ros2 run wmm_drivers install_udev', description=__doc__.split('\n')[0])
    ap.add_argument('--user', default=None, help='the robot user to put into the dialout group (default: you)')
    ap.add_argument('--uninstall', action='store_true', help='remove the rules')
    ap.add_argument('--dry-run', action='store_true', help='print what would be done, change nothing')
    ap.add_argument('--prefix', help='write under this directory instead of /, run no command')
    a = ap.parse_args(argv)
    inst = Installer(a.prefix, a.dry_run)
    user = a.user or invoking_user()
    try:
        if a.uninstall:
            inst.remove(RULES_DEST)
        else:
            inst.write(RULES_DEST, rules_path().read_text())
        inst.run(['udevadm', 'control', '--reload-rules'])
        if not a.uninstall:
            inst.run(['udevadm', 'trigger', '--subsystem-match=tty', '--action=add'])
            if GROUP in user_groups(user):
                inst.say(f'user {user} is in the group {GROUP}: ok')
            else:
                inst.run(['usermod', '-aG', GROUP, user])
                inst.say(f'user {user} joins the group {GROUP} at the next login: log out and in again (or reboot)')
            inst.say('next: plug in the boards, then `ros2 run wmm_drivers check`')
    except (InstallError, OSError) as exc:
        print(f'install_udev: {exc}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
