"""The shipped udev rules (wmm_drivers/udev/99-wmm.rules): udev syntax, the USB identities of
doc/protocol.md, the ports of config/robot.yaml, group access; install_udev; the drivers' and the
check's "why" for a missing rule or group (wmm_drivers.port_diagnosis)."""
import errno
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from wmm_drivers import install_udev, port_diagnosis as D
from wmm_drivers.serial_link import BoardLink, LinkError
from wmm_drivers import protocol as P

PKG = Path(__file__).resolve().parents[1]
RULES = PKG / 'udev' / '99-wmm.rules'

# udev(7): match keys (== !=) and assignment keys (= += -= :=)
MATCH_KEYS = {'ACTION', 'DEVPATH', 'KERNEL', 'NAME', 'SYMLINK', 'SUBSYSTEM', 'DRIVER', 'KERNELS', 'SUBSYSTEMS',
              'DRIVERS', 'TAG', 'TAGS', 'TEST', 'PROGRAM', 'RESULT', 'ATTR', 'ATTRS', 'ENV', 'CONST', 'SYSCTL'}
ASSIGN_KEYS = {'NAME', 'SYMLINK', 'OWNER', 'GROUP', 'MODE', 'TAG', 'ENV', 'ATTR', 'SYSCTL', 'RUN', 'LABEL',
               'GOTO', 'IMPORT', 'OPTIONS', 'SECLABEL'}
TOKEN = re.compile(r'\s*([A-Z_]+)(?:\{([^}]*)\})?\s*(==|!=|\+=|-=|:=|=)\s*"([^"]*)"\s*(?:,|$)')
# which device of the parent chain an ATTRS{} key lives on: one rule's ATTRS must match ONE parent
USB_DEVICE_ATTRS = {'idVendor', 'idProduct', 'serial', 'manufacturer', 'product'}


def parse_rules(text):
    """[(line number, [(key, attr, op, value), ...])] of every rule; raises AssertionError on bad syntax."""
    rules = []
    for n, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith('#'):
            continue
        tokens, pos = [], 0
        while pos < len(line):
            m = TOKEN.match(line, pos)
            assert m, f'line {n}: cannot parse at {line[pos:]!r}'
            key, attr, op, value = m.groups()
            if op in ('==', '!='):
                assert key in MATCH_KEYS, f'line {n}: {key} is not a match key'
            else:
                assert key in ASSIGN_KEYS, f'line {n}: {key} cannot be assigned'
            if key in ('ATTR', 'ATTRS', 'ENV', 'TEST', 'IMPORT', 'SYSCTL'):
                assert attr, f'line {n}: {key} needs {{name}}'
            tokens.append((key, attr, op, value))
            pos = m.end()
        rules.append((n, tokens))
    return rules


def protocol_table():
    """symlink -> (vendor, product, serial prefix, interface) from doc/protocol.md, "USB identity"."""
    text = (PKG / 'doc' / 'protocol.md').read_text()
    section = text.split('## USB identity')[1].split('\n## ')[0]
    out = {}
    for row in re.findall(r'^\|\s*`(/dev/wmm_\w+)`\s*\|\s*`(\w+)`\s*\|\s*`(\w+)`\s*\|\s*`([\w-]+)<n>`\s*\|\s*(\d+)\s*\|',
                          section, re.M):
        out[row[0]] = row[1:]
    return out


def test_rules_parse_and_each_makes_one_wmm_name_with_group_access():
    rules = parse_rules(RULES.read_text())
    labels = {v for _, toks in rules for k, _, op, v in toks if k == 'LABEL'}
    gotos = {v for _, toks in rules for k, _, op, v in toks if k == 'GOTO'}
    assert gotos <= labels, 'GOTO to a missing LABEL'
    made = {}
    for n, toks in rules:
        links = [v for k, _, op, v in toks if k == 'SYMLINK' and op == '+=']
        if not links:
            continue
        assert len(links) == 1, n
        keys = {(k, a): (op, v) for k, a, op, v in toks}
        attrs = [a for k, a, op, v in toks if k == 'ATTRS']
        assert set(attrs) <= USB_DEVICE_ATTRS, f'line {n}: ATTRS of different parent devices never match together'
        assert keys[('SUBSYSTEMS', None)] == ('==', 'usb')
        assert keys[('GROUP', None)] == ('=', D.GROUP) and keys[('MODE', None)] == ('=', '0660')
        assert keys[('ENV', 'ID_MM_DEVICE_IGNORE')] == ('=', '1')
        iface = keys.get(('ENV', 'ID_USB_INTERFACE_NUM'), ('==', '00'))[1]
        made['/dev/' + links[0]] = (keys[('ATTRS', 'idVendor')][1], keys[('ATTRS', 'idProduct')][1],
                                    keys[('ATTRS', 'serial')][1].rstrip('*'), iface)
    # the rules, protocol.md and port_diagnosis.USB_IDS say the same, for every port of robot.yaml
    assert made == protocol_table()
    assert made == {u.symlink: (u.vendor, u.product, u.serial_prefix, u.interface) for u in D.USB_IDS}
    cfg = yaml.safe_load((PKG / 'config' / 'robot.yaml').read_text())
    assert set(made) == {v['ros__parameters']['port'] for k, v in cfg.items() if k.endswith('_driver')}
    # the arm board's two interfaces differ only by the interface number
    assert made['/dev/wmm_arm_joints'][:3] == made['/dev/wmm_arm_motors'][:3]
    assert len({v for v in made.values()}) == len(made)      # no two names for one device


def test_parser_rejects_what_udev_rejects():
    for bad in ('SUBSYSTEM=="tty" SYMLINK+="x"',               # missing comma
                'SUBSYSTEM="tty", SYMLINK+="x"',                # SUBSYSTEM cannot be assigned
                'ATTRS=="1209", SYMLINK+="x"',                  # ATTRS without {name}
                'KERNEL=="ttyACM*", SYMLINK+=x'):               # unquoted value
        with pytest.raises(AssertionError):
            parse_rules(bad)


def test_udevadm_verify_accepts_the_rules():
    udevadm = shutil.which('udevadm')
    if not udevadm:
        pytest.skip('udevadm is not installed here (Debian: apt-get install udev); the parser test above checks the syntax')
    help_text = subprocess.run([udevadm, '--help'], capture_output=True, text=True).stdout
    if 'verify' not in help_text:
        pytest.skip('this udevadm has no `verify` (systemd < 253); the parser test above checks the syntax')
    proc = subprocess.run([udevadm, 'verify', '--resolve-names=never', str(RULES)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_rules_are_installed_with_the_package():
    install = Path(os.environ.get('WMM_WS_INSTALL', PKG.parents[0] / 'ros2_ws' / 'install'))
    share = install / 'wmm_drivers' / 'share' / 'wmm_drivers' / 'udev' / RULES.name
    assert share.is_file(), 'setup.py does not install udev/*.rules (run make setup)'
    assert share.read_text() == RULES.read_text()


def test_install_udev_prefix_dry_run_and_uninstall(tmp_path, capsys):
    assert install_udev.main(['--dry-run', '--user', 'root']) == 0
    out = capsys.readouterr().out
    assert 'would write /etc/udev/rules.d/99-wmm.rules' in out
    assert 'would run: ' in out and 'udevadm control --reload-rules' in out
    assert 'udevadm trigger --subsystem-match=tty --action=add' in out
    assert not (tmp_path / 'etc').exists()
    assert install_udev.main(['--prefix', str(tmp_path), '--user', 'nobody']) == 0
    out = capsys.readouterr().out
    dest = tmp_path / 'etc' / 'udev' / 'rules.d' / '99-wmm.rules'
    assert dest.read_text() == RULES.read_text() and (dest.stat().st_mode & 0o777) == 0o644
    assert 'usermod -aG dialout nobody' in out           # nobody is not in dialout
    assert install_udev.main(['--prefix', str(tmp_path), '--uninstall']) == 0
    assert not dest.exists()


# -- why a port does not open ---------------------------------------------------------------------
def _sysfs(tmp_path, *devices):
    root = tmp_path / 'sys'
    for i, (vid, pid, serial) in enumerate(devices):
        d = root / f'1-{i}'
        d.mkdir(parents=True)
        (d / 'idVendor').write_text(vid + '\n')
        (d / 'idProduct').write_text(pid + '\n')
        (d / 'serial').write_text(serial + '\n')
    root.mkdir(exist_ok=True)
    return str(root)


def test_missing_wmm_port_names_the_rule_or_the_cable(tmp_path):
    rules_dir = tmp_path / 'rules.d'
    rules_dir.mkdir()
    kw = dict(rules_dirs=[str(rules_dir)], sys_usb=_sysfs(tmp_path, ('1209', '57a4', 'WMM-BASE-7')))
    hint = D.open_error_hint('/dev/wmm_base', errno.ENOENT, **kw)
    assert hint == 'no udev rule creates /dev/wmm_base: install the WMM rules with `ros2 run wmm_drivers install_udev`'
    (rules_dir / '99-wmm.rules').write_text(RULES.read_text())
    assert 'a base board is connected (USB 1209:57a4, serial WMM-BASE-7) but /dev/wmm_base was not created' \
        in D.open_error_hint('/dev/wmm_base', errno.ENOENT, **kw)
    hint = D.open_error_hint('/dev/wmm_touch', errno.ENOENT, **kw)
    assert hint == (f'the udev rule is installed ({rules_dir / "99-wmm.rules"}) but no touch-sensor board '
                    f'(USB 1209:57a1) is connected: check its USB cable and power')
    assert D.open_error_hint('/dev/ttyUSB9', errno.ENOENT, **kw) == ''       # not a udev name: nothing to add
    assert 'another process has the port open' in D.open_error_hint('/dev/wmm_base', errno.EAGAIN)


def test_permission_hint_names_the_group_and_a_stale_session(tmp_path):
    import grp
    dev = tmp_path / 'dev'
    dev.write_text('')
    os.chmod(dev, 0o660)
    gid = os.stat(dev).st_gid
    group = grp.getgrgid(gid).gr_name
    hint = D.open_error_hint(str(dev), errno.EACCES, user='someone', groups=[])
    assert hint.endswith(f'user someone is not in the group {group}: sudo usermod -aG {group} someone, then '
                         f'log out and in again')
    members = grp.getgrgid(gid).gr_mem
    if members:
        hint = D.open_error_hint(str(dev), errno.EACCES, user=members[0], groups=[])
        assert 'is in the group' in hint and 'log out and in again' in hint
    os.chmod(dev, 0o600)
    assert 'no group read/write: the WMM udev rule' in D.open_error_hint(str(dev), errno.EACCES, user='x', groups=[])


def test_a_driver_configure_failure_carries_the_hint(tmp_path):
    """What the drivers log and publish at a failed configure is the LinkError's sentence: with an
    unplugged board (the udev symlink left dangling) it says so."""
    os.symlink('/dev/ttyACM_wmm_gone', tmp_path / 'wmm_base')
    link = BoardLink(str(tmp_path / 'wmm_base'), 115200, P.BoardKind.BASE, hello_timeout=0.2)
    with pytest.raises(LinkError) as exc:
        link.connect()
    assert str(exc.value) == (f'cannot open serial port {tmp_path / "wmm_base"} at 115200 baud: no such file or '
                              f'directory; {tmp_path / "wmm_base"} points to /dev/ttyACM_wmm_gone, which is gone: the '
                              f'board was unplugged or lost power; check its USB cable and power.')


def test_busy_hint_names_the_process_holding_the_lock(tmp_path):
    """The drivers flock their port (pyserial exclusive=True): the hint names whoever holds the lock
    (from /proc/locks) by pid and program (the script, not its interpreter); unlocked, the general wording."""
    import sys
    dev = tmp_path / 'dev'
    dev.write_text('')
    assert D.open_error_hint(str(dev), errno.EAGAIN) == (
        'another process has the port open (a running driver or the wmm-robot service: sudo systemctl stop '
        'wmm-robot)')
    prog = tmp_path / 'holder_prog'
    prog.write_text(f'#!{sys.executable}\nimport fcntl, sys\nf = open(sys.argv[1])\n'
                    f'fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)\nprint("locked", flush=True)\nsys.stdin.read()\n')
    prog.chmod(0o755)
    holder = subprocess.Popen([str(prog), str(dev)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == 'locked\n'
        assert D.lock_holders(str(dev)) == [(holder.pid, 'holder_prog')]
        assert D.open_error_hint(str(dev), errno.EAGAIN) == (
            f'pid {holder.pid} (holder_prog) holds it: stop that process (a running driver or the wmm-robot '
            f'service: sudo systemctl stop wmm-robot)')
    finally:
        holder.stdin.close()
        holder.wait(timeout=10)
    assert D.lock_holders(str(dev)) == []
