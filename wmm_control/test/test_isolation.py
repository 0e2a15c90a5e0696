"""The domain claim and the clean-up of stale Fast DDS shared-memory ports of a claimed domain."""
from pathlib import Path

from wmm_control.testing import isolation as I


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
