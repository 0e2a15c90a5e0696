"""Keep DDS traffic on this machine and give every run its own ROS_DOMAIN_ID.

A domain id is claimed by holding an exclusive ``flock`` on ``$TMPDIR/wmm-ros-domains/<id>.lock`` for
the life of the process, so parallel test runs, ``make sim`` runs and CI on one machine never share
a domain. ROS-free: call :func:`apply_local_dds_env` before ``rclpy.init()`` and before spawning nodes.
"""
from __future__ import annotations

import fcntl
import os
import random
import re
import tempfile
import time
from pathlib import Path
from typing import Dict, Optional

# Domain ids 1..100 keep Fast DDS's default port mapping valid for many participants per domain.
DOMAIN_MIN, DOMAIN_MAX = 1, 100
_held = []  # open lock files; closing them (process exit) releases the domain


def profile_path() -> Path:
    """The Fast DDS profile that binds to 127.0.0.1 and shared memory only."""
    here = Path(__file__).resolve()
    for base in (here.parents[2] / 'config', here.parents[1] / 'config'):
        candidate = base / 'fastdds_localhost.xml'
        if candidate.is_file():
            return candidate
    from ament_index_python.packages import get_package_share_directory  # installed, non-symlink
    return Path(get_package_share_directory('wmm_control')) / 'config' / 'fastdds_localhost.xml'


def claim_domain_id(lock_dir: Optional[Path] = None) -> int:
    """Claim a free domain id for this process (held until exit) and return it."""
    lock_dir = Path(lock_dir or Path(tempfile.gettempdir()) / 'wmm-ros-domains')
    lock_dir.mkdir(parents=True, exist_ok=True)
    ids = list(range(DOMAIN_MIN, DOMAIN_MAX + 1))
    random.shuffle(ids)
    for domain in ids:
        f = open(lock_dir / f'{domain}.lock', 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        f.write(f'{os.getpid()}\n')
        f.flush()
        _held.append(f)
        remove_stale_shm_ports(domain)
        return domain
    raise RuntimeError(f'no free ROS_DOMAIN_ID in {DOMAIN_MIN}..{DOMAIN_MAX}: every lock in {lock_dir} is held')


def shm_port_names(domain_id: int):
    """The /dev/shm names of Fast DDS's shared-memory ports of ``domain_id``: a port is numbered like its
    UDP twin (7400 + 250 d + offset, offset < 250), with a named mutex beside it."""
    base = 7400 + 250 * domain_id
    for port in range(base, base + 250):
        yield f'fastrtps_port{port}'
        yield f'sem.fastrtps_port{port}_mutex'


def remove_stale_shm_ports(domain_id: int, shm_dir: Path = Path('/dev/shm')) -> int:
    """Unlink the shared-memory port files of ``domain_id`` left by earlier runs; how many.

    Why: the port files are named by domain and participant index, so they outlive a process killed
    with SIGKILL (the fault tests do it on purpose) and are reused by the next run on that domain,
    possibly with a mutex still held by the dead process. Only called once this process holds the
    domain's claim, so no run of ours is using them; a live process keeps what it mapped, new
    participants create fresh files.
    """
    n = 0
    if not shm_dir.is_dir():
        return 0
    for name in shm_port_names(domain_id):
        try:
            (shm_dir / name).unlink()
            n += 1
        except OSError:          # absent, or another user's: leave it
            pass
    return n


_SEGMENT_LOCK = re.compile(r'^fastrtps_[0-9a-f]{16}_el$')


def remove_zombie_shm_segments(shm_dir: Path = Path('/dev/shm'), min_age_s: float = 60.0) -> int:
    """Unlink the Fast DDS shared-memory segments whose owner process is gone; how many.

    Why: every participant maps a segment ``fastrtps_<16 hex>`` (a few hundred kB) with a lock file
    ``<segment>_el`` that its process holds with ``flock`` while alive; a process killed with SIGKILL
    (the fault tests do it on purpose) leaves both behind, and /dev/shm fills up run after run. Same rule
    as Fast DDS's ``fastdds shm clean``: a lock file nobody holds marks a zombie. Unlike that tool it
    leaves segments younger than ``min_age_s``, so a participant that has created its lock file but
    not locked it yet (another run starting now) is never touched.
    """
    n = 0
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return 0
    now = time.time()
    for name in names:
        if not _SEGMENT_LOCK.match(name):
            continue
        lock = shm_dir / name
        try:
            if now - lock.stat().st_mtime < min_age_s:
                continue
            with open(lock, 'ab') as f:            # another user's file: OSError, left alone
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                (shm_dir / name[:-3]).unlink(missing_ok=True)
                lock.unlink()
            n += 1
        except OSError:                             # held (alive), gone meanwhile, or not ours
            continue
    return n


def local_dds_env(domain_id: int) -> Dict[str, str]:
    """Environment variables that confine DDS to this machine on ``domain_id``."""
    profile = str(profile_path())
    return {
        'ROS_DOMAIN_ID': str(domain_id),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
        'FASTRTPS_DEFAULT_PROFILES_FILE': profile,
        'FASTDDS_DEFAULT_PROFILES_FILE': profile,
        'RCUTILS_COLORIZED_OUTPUT': '0',
        'PYTHONUNBUFFERED': '1',
    }


def apply_local_dds_env(domain_id: Optional[int] = None) -> int:
    """Claim a domain (unless given) and export the local-only DDS settings into ``os.environ``."""
    if domain_id is None:
        domain_id = claim_domain_id()
    os.environ.update(local_dds_env(domain_id))
    return domain_id
