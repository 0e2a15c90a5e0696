"""The domain claim and the clean-up of stale Fast DDS shared-memory ports of a claimed domain."""
from pathlib import Path

from wmm_sim import dds_isolation as I


def test_only_the_claimed_domains_port_files_are_removed(tmp_path: Path):
    mine = ['fastrtps_port7910', 'sem.fastrtps_port7910_mutex', 'fastrtps_port7913']   # domain 2
    other = ['fastrtps_port8161', 'sem.fastrtps_port8161_mutex',                       # domain 3
             'fastrtps_0123456789abcdef', 'unrelated']
    for name in mine + other:
        (tmp_path / name).write_text('x')
    assert I.remove_stale_shm_ports(2, tmp_path) == len(mine)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(other)
    assert I.remove_stale_shm_ports(2, tmp_path) == 0            # nothing left: idempotent
    assert I.remove_stale_shm_ports(2, tmp_path / 'absent') == 0


def test_port_numbers_follow_the_udp_port_mapping():
    names = list(I.shm_port_names(12))
    assert 'fastrtps_port10411' in names and 'sem.fastrtps_port10411_mutex' in names   # 7400 + 250*12 + 11
    assert 'fastrtps_port10650' not in names and 'fastrtps_port10399' not in names


def test_a_claimed_domain_is_exclusive(tmp_path: Path):
    a = I.claim_domain_id(tmp_path)
    lock = tmp_path / f'{a}.lock'
    assert lock.is_file() and lock.read_text().strip().isdigit()
    b = I.claim_domain_id(tmp_path)          # the same process claims another one, never the same
    assert a != b and I.DOMAIN_MIN <= b <= I.DOMAIN_MAX


def _segment(shm: Path, name: str, age_s: float):
    import os
    import time
    for f in (shm / name, shm / f'{name}_el'):
        f.write_bytes(b'x')
        os.utime(f, (time.time() - age_s, time.time() - age_s))


def test_only_unheld_old_segments_are_removed(tmp_path: Path):
    import fcntl
    _segment(tmp_path, 'fastrtps_00000000000000aa', 120)   # zombie: nobody holds its lock
    _segment(tmp_path, 'fastrtps_00000000000000bb', 120)   # alive: its lock is held
    _segment(tmp_path, 'fastrtps_00000000000000cc', 1)     # being created: too young to judge
    (tmp_path / 'fastrtps_port7910').write_text('x')        # ports are remove_stale_shm_ports' job
    with open(tmp_path / 'fastrtps_00000000000000bb_el', 'ab') as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        assert I.remove_zombie_shm_segments(tmp_path, min_age_s=60) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        'fastrtps_00000000000000bb', 'fastrtps_00000000000000bb_el',
        'fastrtps_00000000000000cc', 'fastrtps_00000000000000cc_el', 'fastrtps_port7910']
    assert I.remove_zombie_shm_segments(tmp_path / 'absent') == 0


def test_a_live_participants_segment_is_never_removed(tmp_path: Path):
    """The real thing: this process's own Fast DDS segment in /dev/shm survives a clean-up."""
    import rclpy
    shm = Path('/dev/shm')
    before = {p.name for p in shm.glob('fastrtps_*_el')} if shm.is_dir() else set()
    from rclpy.context import Context
    ctx = Context()                     # its own participant, whatever else this session runs
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node('isolation_probe', context=ctx)
        mine = {p.name for p in shm.glob('fastrtps_*_el')} - before
        assert mine, 'Fast DDS created no shared-memory segment (profile without SHM?)'
        import os
        for n in mine:                  # old enough to judge: only the held lock can save it
            os.utime(shm / n, (0, 0))
        I.remove_zombie_shm_segments(shm)
        assert all((shm / n).exists() and (shm / n[:-3]).exists() for n in mine)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_the_profile_drops_a_dead_participant_sooner_but_never_within_ten_announcements():
    """The loopback profile's lease (how long a silent participant counts as alive) is shorter than Fast
    DDS's 20 s default, so a SIGKILLed node leaves the graph sooner, and at least 10 of its announcement
    periods, so a participant starved for a moment is not dropped."""
    import xml.etree.ElementTree as ET
    from wmm_sim.dds_isolation import profile_path
    ns = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    disc = ET.parse(profile_path()).getroot().find('.//f:participant/f:rtps/f:builtin/f:discovery_config', ns)
    assert disc is not None

    def seconds(tag):
        d = disc.find(f'f:{tag}', ns)
        assert d is not None, tag
        return int(d.find('f:sec', ns).text) + int(d.find('f:nanosec', ns).text) * 1e-9
    lease, announce = seconds('leaseDuration'), seconds('leaseAnnouncement')
    assert lease < 20.0
    assert lease >= 10 * announce
    # the order of Fast DDS's schema (discoverySettingsType): leaseDuration, leaseAnnouncement, initialAnnouncements
    tags = [c.tag.split('}')[1] for c in disc]
    assert tags.index('leaseDuration') < tags.index('leaseAnnouncement') < tags.index('initialAnnouncements')
