"""make setup: clear one-sentence failures for bad environments, and an idempotent wheel repair."""
import os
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
    d.mkdir(parents=True)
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
    fake.write_text('#!/bin/sh\nexit 1\n')   # answers no version check: not a tested CPython
    fake.chmod(0o755)
    path = _bin_dir(tmp_path, ['dirname', 'cmake', 'g++'])
    r = _run_setup(tmp_path, path, WMM_PYTHON=str(fake))
    assert r.returncode != 0
    line = r.stderr.strip()
    assert '\n' not in line and 'is not CPython 3.12 or 3.11' in line and 'install python3.12 or python3.11' in line, r.stderr


def test_no_tested_python_at_all_is_one_clear_sentence(tmp_path):
    path = _bin_dir(tmp_path, ['dirname', 'cmake', 'g++'])
    r = _run_setup(tmp_path, path)
    assert r.returncode != 0
    assert 'CPython 3.12 or 3.11 is required' in r.stderr and r.stderr.strip().count('\n') == 0, r.stderr


def _fake_python(path, version):
    """A stand-in CPython ``version`` ('3.12') at ``path``: it answers scripts/pythons.sh's query (its
    version and executable) and the venv check; anything else fails."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text('#!/bin/sh\ncase "$*" in\n'
                    f'  *sys.executable*) echo "{version} $0";;\n'
                    '  *"import venv, ensurepip"*) exit 0;;\n'
                    '  *) exit 3;;\nesac\n')
    path.chmod(0o755)
    return path


def _plan(tmp_path, pythons, pyenv=(), shim=None, **env):
    """What `setup.sh --print` chooses on a PATH whose only Pythons are ``pythons`` ({name: version})
    and a pyenv root holding the builds ``pyenv`` (versions such as '3.12.1'); ``shim``: a command on
    PATH that fails as pyenv's shim of a version not selected does."""
    path = _bin_dir(tmp_path, ['dirname', 'cmake', 'g++'])
    for name, version in pythons.items():
        _fake_python(path / name, version)
    if shim:
        (path / shim).write_text(f'#!/bin/sh\necho "pyenv: {shim}: command not found" >&2\nexit 127\n')
        (path / shim).chmod(0o755)
    for v in pyenv:
        _fake_python(tmp_path / 'pyenv' / 'versions' / v / 'bin' / f'python{v.rsplit(".", 1)[0]}', v.rsplit('.', 1)[0])
    e = {'PATH': str(path), 'HOME': str(tmp_path), 'PYENV_ROOT': str(tmp_path / 'pyenv'), **env}
    r = subprocess.run([shutil.which('bash'), str(SETUP), '--print'], env=e, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    return r.stdout.strip()


@pytest.mark.parametrize('pythons, pyenv, chosen', [
    ({'python3': '3.12', 'python3.11': '3.11'}, (), 'python3 (3.12)'),          # the robot PC's own Python
    ({'python3': '3.11', 'python3.12': '3.12'}, (), 'python3 (3.11)'),          # this machine's
    ({'python3': '3.13', 'python3.11': '3.11'}, ('3.12.1',), 'python3.12 (3.12)'),  # newest tested, in pyenv
    ({'python3.11': '3.11'}, (), 'python3.11 (3.11)'),                          # the only one there is
    ({}, ('3.12.1', '3.12.10', '3.11.7'), '3.12.10/bin/python3.12 (3.12)'),     # newest pyenv build of 3.12
])
def test_default_python_is_the_systems_when_tested_else_the_newest_tested(tmp_path, pythons, pyenv, chosen):
    plan = _plan(tmp_path, pythons, pyenv)
    assert f'{chosen}, venv: ' in plan, plan
    assert plan.endswith('venv: .venv, workspace: ros2_ws/install'), plan


def test_wmm_python_312_is_accepted_with_its_own_venv_and_workspace(tmp_path):
    """python3.12 beside a default 3.11: its own .venv-py3.12 and ros2_ws/install-py3.12; the bare name
    works where it is only a pyenv build (its shim on PATH fails when 3.12 is not selected)."""
    plan = _plan(tmp_path, {'python3': '3.11'}, ('3.12.1',), WMM_PYTHON='python3.12', shim='python3.12')
    assert '/pyenv/versions/3.12.1/bin/python3.12 (3.12), venv: .venv-py3.12, workspace: ros2_ws/install-py3.12' in plan, plan
    plan = _plan(tmp_path / 'b', {'python3': '3.12', 'python3.11': '3.11'}, WMM_PYTHON='python3.11')
    assert 'python3.11 (3.11), venv: .venv-py3.11, workspace: ros2_ws/install-py3.11' in plan, plan
    plan = _plan(tmp_path / 'c', {'python3': '3.12'}, WMM_PYTHON='python3')
    assert plan.endswith('python3 (3.12), venv: .venv, workspace: ros2_ws/install'), plan


def test_python_313_is_refused_in_one_sentence(tmp_path):
    path = _bin_dir(tmp_path, ['dirname', 'cmake', 'g++'])
    fake = _fake_python(tmp_path / 'python3.13', '3.13')
    r = _run_setup(tmp_path, path, WMM_PYTHON=str(fake))
    assert r.returncode != 0
    assert r.stderr.strip() == (f'setup: ERROR: {fake} is not CPython 3.12 or 3.11 (the pinned ROS 2 Jazzy wheels are '
                                'built for them): install python3.12 or python3.11, or set WMM_PYTHON to one.'), r.stderr


def test_the_ci_runs_on_each_tested_python_found(tmp_path):
    """The list WMM_TEST_PYTHONS=all make test (CI) runs the suite on: each tested CPython, newest first."""
    path = _bin_dir(tmp_path, [])
    _fake_python(path / 'python3.11', '3.11')
    _fake_python(path / 'python3.13', '3.13')
    _fake_python(tmp_path / 'pyenv' / 'versions' / '3.12.1' / 'bin' / 'python3.12', '3.12')
    e = {'PATH': str(path), 'HOME': str(tmp_path), 'PYENV_ROOT': str(tmp_path / 'pyenv')}
    r = subprocess.run([shutil.which('bash'), '-c', f'source {ROOT}/scripts/pythons.sh && _wmm_test_pythons'],
                       env=e, capture_output=True, text=True, timeout=60, check=True)
    assert r.stdout.splitlines() == [f'3.12 {tmp_path}/pyenv/versions/3.12.1/bin/python3.12',
                                     f'3.11 {path}/python3.11'], r.stdout


@pytest.mark.parametrize('builder', ['cp311-cp311', 'cp312-cp312'])
def test_wheel_cmake_repair_is_idempotent(tmp_path, builder):
    """The wheels name their builder's Python, /opt/python/cp3XX-cp3XX, whichever CPython they are for."""
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    wrapper = venv / 'bin' / 'python'   # a wrapper keeps sys.prefix = the real venv (a symlink would not)
    wrapper.write_text(f'#!/bin/sh\nexec {VENV_PY} "$@"\n')
    wrapper.chmod(0o755)
    cm = venv / 'share' / 'demo_msgs' / 'cmake'
    cm.mkdir(parents=True)
    broken = cm / 'export_demo__rosidl_generator_pyExport.cmake'
    pyver = f'python3.{builder[3:5]}'
    broken.write_text(f'INTERFACE_INCLUDE_DIRECTORIES "/opt/python/{builder}/include/{pyver};'
                      f'/opt/python/{builder}/lib/{pyver}/site-packages/numpy/_core/include"\n')
    first = subprocess.run(['bash', str(REPAIR), str(venv)], capture_output=True, text=True, check=True)
    assert 'repairing 1 wheel cmake files' in first.stdout
    repaired = broken.read_text()
    assert '/opt/python' not in repaired
    import numpy
    import sysconfig
    assert repaired == (f'INTERFACE_INCLUDE_DIRECTORIES "{sysconfig.get_paths()["include"]};'
                        f'{numpy.get_include()}"\n'), repaired
    second = subprocess.run(['bash', str(REPAIR), str(venv)], capture_output=True, text=True, check=True)
    assert 'skip' in second.stdout and broken.read_text() == repaired


def test_wheel_cmake_repair_refuses_an_unknown_layout(tmp_path):
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    (venv / 'bin' / 'python').write_text(f'#!/bin/sh\nexec {VENV_PY} "$@"\n')
    (venv / 'bin' / 'python').chmod(0o755)
    cm = venv / 'share' / 'demo_msgs' / 'cmake'
    cm.mkdir(parents=True)
    (cm / 'x.cmake').write_text('"/opt/python/cp312-cp312/lib/libpython3.12.so"\n')
    r = subprocess.run(['bash', str(REPAIR), str(venv)], capture_output=True, text=True)
    assert r.returncode == 1 and "left paths to the wheel builder's /opt/python" in r.stderr, r.stderr


def test_installed_venv_has_no_unrepaired_cmake_files():
    share = Path(sys.prefix) / 'share'
    if not share.is_dir():
        pytest.skip('venv is not the ROS prefix')
    bad = [p for p in share.rglob('*.cmake') if '/opt/python/cp3' in p.read_text(errors='ignore')]
    assert not bad, bad[:3]


def test_suite_runs_on_the_workspace_of_its_own_python():
    """env.sh put this CPython's workspace on the path: its wmm_msgs was built for this CPython."""
    install = Path(os.environ['WMM_WS_INSTALL'])
    import wmm_msgs
    here = f'python{sys.version_info[0]}.{sys.version_info[1]}'
    assert Path(wmm_msgs.__file__).resolve().is_relative_to(install.resolve()) or \
        str(install) in wmm_msgs.__file__, (wmm_msgs.__file__, install)
    assert (install / 'wmm_msgs' / 'lib' / here / 'site-packages' / 'wmm_msgs').is_dir(), install
    assert sys.prefix.startswith(str(ROOT / '.venv')), sys.prefix
