"""make setup: clear one-sentence failures for bad environments, and an idempotent wheel repair."""
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SETUP = ROOT / 'scripts' / 'setup.sh'
REPAIR = ROOT / 'scripts' / 'repair_wheel_cmake.sh'
VENV_PY = Path(sys.prefix) / 'bin' / 'python'

pytestmark = pytest.mark.skipif(Path('/opt/ros/jazzy').exists(), reason='system ROS present: wheel mode not used')


def _bin_dir(tmp_path, tools):
    """A PATH directory holding only ``tools`` (links to the real ones)."""
    d = tmp_path / 'bin'
    d.mkdir()
    for tool in tools:
        real = shutil.which(tool)
        assert real, f'{tool} is needed to run this test'
        (d / tool).symlink_to(real)
    return d


def _run_setup(tmp_path, path, **env):
    e = {'PATH': str(path), 'HOME': str(tmp_path), 'WMM_VENV': str(tmp_path / 'venv'), **env}
    return subprocess.run([shutil.which('bash'), str(SETUP)], env=e, capture_output=True, text=True, timeout=60)


def test_missing_compiler_is_one_clear_sentence(tmp_path):
    path = _bin_dir(tmp_path, ['dirname', 'cmake'])
    r = _run_setup(tmp_path, path)
    assert r.returncode != 0
    err = r.stderr.strip().splitlines()
    assert len(err) == 1 and 'compiler is missing' in err[0] and 'install' in err[0], r.stderr


def test_missing_cmake_is_one_clear_sentence(tmp_path):
    path = _bin_dir(tmp_path, ['dirname'])
    r = _run_setup(tmp_path, path)
    assert r.returncode != 0
    assert r.stderr.strip().count('\n') == 0 and 'cmake is missing' in r.stderr, r.stderr


def test_unsupported_python_is_one_clear_sentence(tmp_path):
    fake = tmp_path / 'python3.10'
    fake.write_text('#!/bin/sh\nexit 1\n')   # answers no version check: not CPython 3.11
    fake.chmod(0o755)
    path = _bin_dir(tmp_path, ['dirname', 'cmake', 'g++'])
    r = _run_setup(tmp_path, path, WMM_PYTHON=str(fake))
    assert r.returncode != 0
    line = r.stderr.strip()
    assert '\n' not in line and 'CPython 3.11' in line and 'install python3.11' in line, r.stderr


def test_no_python311_at_all_is_one_clear_sentence(tmp_path):
    path = _bin_dir(tmp_path, ['dirname', 'cmake', 'g++'])
    r = _run_setup(tmp_path, path)
    assert r.returncode != 0
    assert 'CPython 3.11 is required' in r.stderr and r.stderr.strip().count('\n') == 0, r.stderr


def test_wheel_cmake_repair_is_idempotent(tmp_path):
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    wrapper = venv / 'bin' / 'python'   # a wrapper keeps sys.prefix = the real venv (a symlink would not)
    wrapper.write_text(f'#!/bin/sh\nexec {VENV_PY} "$@"\n')
    wrapper.chmod(0o755)
    cm = venv / 'share' / 'demo_msgs' / 'cmake'
    cm.mkdir(parents=True)
    broken = cm / 'export_demo__rosidl_generator_pyExport.cmake'
    broken.write_text('INTERFACE_INCLUDE_DIRECTORIES "/opt/python/cp311-cp311/include/python3.11;'
                      '/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"\n')
    first = subprocess.run(['bash', str(REPAIR), str(venv)], capture_output=True, text=True, check=True)
    assert 'repairing 1 wheel cmake files' in first.stdout
    repaired = broken.read_text()
    assert '/opt/python' not in repaired
    import numpy
    import sysconfig
    assert sysconfig.get_paths()['include'] in repaired and numpy.get_include() in repaired
    second = subprocess.run(['bash', str(REPAIR), str(venv)], capture_output=True, text=True, check=True)
    assert 'skip' in second.stdout and broken.read_text() == repaired


def test_installed_venv_has_no_unrepaired_cmake_files():
    share = Path(sys.prefix) / 'share'
    if not share.is_dir():
        pytest.skip('venv is not the ROS prefix')
    bad = [p for p in share.rglob('*.cmake') if '/opt/python/cp311-cp311' in p.read_text(errors='ignore')]
    assert not bad, bad[:3]
