"""Writing system files and running system commands for install_udev / install_service (ROS-free).

Three modes, the same steps: ``--dry-run`` prints each file and command and changes nothing;
``--prefix DIR`` writes the files under DIR (``DIR/etc/...``) and runs no command (tests, packaging);
otherwise files are written and commands run, through ``sudo`` when this process is not root (so
``ros2 run wmm_drivers install_udev`` works from a normal shell with the ROS environment sourced,
which ``sudo ros2 ...`` would drop).
"""
from __future__ import annotations

import os
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import List, Optional, Sequence, TextIO


class InstallError(Exception):
    """A step failed; one sentence."""


class Installer:
    def __init__(self, prefix: Optional[str] = None, dry_run: bool = False, out: Optional[TextIO] = None):
        self.prefix = Path(prefix) if prefix else None
        self.dry_run = dry_run
        self.out = out
        self.root = os.geteuid() == 0

    @property
    def live(self) -> bool:
        """True when commands really run (neither --dry-run nor --prefix)."""
        return not self.dry_run and self.prefix is None

    def say(self, text: str) -> None:
        print(text, file=self.out or sys.stdout, flush=True)

    def target(self, path: str) -> Path:
        return self.prefix / path.lstrip('/') if self.prefix else Path(path)

    def _sudo(self, argv: Sequence[str]) -> List[str]:
        return list(argv) if self.root else ['sudo', *argv]

    def write(self, path: str, text: str, mode: int = 0o644) -> Path:
        dest = self.target(path)
        if self.dry_run:
            self.say(f'would write {dest} (mode {mode:04o}):')
            self.say(''.join(f'    {ln}\n' for ln in text.splitlines()).rstrip('\n'))
            return dest
        if self.prefix is not None or self.root:
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_text(text)
            os.chmod(dest, mode)
        else:
            with tempfile.NamedTemporaryFile('w', delete=False, suffix='.wmm') as tmp:
                tmp.write(text)
            try:
                self._call(['install', '-D', '-m', f'{mode:04o}', tmp.name, str(dest)])
            finally:
                os.unlink(tmp.name)
        self.say(f'wrote {dest}')
        return dest

    def remove(self, path: str) -> None:
        dest = self.target(path)
        if self.dry_run:
            self.say(f'would remove {dest}')
            return
        if not dest.exists():
            self.say(f'{dest}: not installed')
            return
        if self.prefix is not None or self.root:
            dest.unlink()
        else:
            self._call(['rm', '-f', str(dest)])
        self.say(f'removed {dest}')

    def run(self, argv: Sequence[str], check: bool = True) -> int:
        """Run a system command (with sudo unless root); printed only with --dry-run / --prefix."""
        if not self.live:
            self.say(f'would run: {shlex.join(self._sudo(argv))}')
            return 0
        return self._call(argv, check)

    def _call(self, argv: Sequence[str], check: bool = True) -> int:
        full = self._sudo(argv)
        self.say(f'running: {shlex.join(full)}')
        try:
            rc = subprocess.run(full).returncode
        except FileNotFoundError:
            raise InstallError(f'{full[0]} is not installed on this machine') from None
        if rc != 0 and check:
            raise InstallError(f'`{shlex.join(full)}` failed (exit {rc})')
        return rc


def invoking_user() -> str:
    from wmm_drivers.port_diagnosis import _user
    return _user()


def user_groups(user: str) -> List[str]:
    """Groups of ``user`` from the group database (what a new login session gets)."""
    import grp
    import pwd
    try:
        primary = pwd.getpwnam(user).pw_gid
    except KeyError:
        return []
    return sorted({g.gr_name for g in grp.getgrall() if user in g.gr_mem or g.gr_gid == primary})
