"""A clean, plain `colcon build` of ros2_ws (what a robot PC runs: no --symlink-install) works."""
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('wmm_msgs', 'wmm_control', 'wmm_drivers', 'wmm_sim')

pytestmark = pytest.mark.slow


def test_clean_plain_colcon_build(tmp_path):
    colcon = shutil.which('colcon')
    if colcon is None:
        pytest.skip('colcon not on PATH')
    cmd = [colcon, '--log-base', str(tmp_path / 'log'), 'build', '--base-paths', str(ROOT / 'ros2_ws' / 'src'),
           '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install'),
           '--event-handlers', 'console_cohesion-', 'summary+', '--cmake-args',
           f'-DPython3_EXECUTABLE={sys.executable}', '-DBUILD_TESTING=OFF']
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    install = tmp_path / 'install'
    for pkg in PACKAGES:
        assert (install / pkg / 'share' / pkg / 'package.xml').is_file(), pkg
    # every console script declared in setup.py is installed where `ros2 run` looks for it
    for pkg in PACKAGES[1:]:
        setup_text = (ROOT / pkg / 'setup.py').read_text()
        exes = re.findall(r"'(\w+) = [\w.]+:\w+'", setup_text)
        assert exes, pkg
        for exe in exes:
            assert (install / pkg / 'lib' / pkg / exe).is_file(), f'{pkg}/{exe} not installed'
    # the robot PC's system files ship with wmm_drivers (issue 17)
    rules = install / 'wmm_drivers' / 'share' / 'wmm_drivers' / 'udev' / '99-wmm.rules'
    assert rules.read_text() == (ROOT / 'wmm_drivers' / 'udev' / '99-wmm.rules').read_text()
    # the generated message package imports from the plain install
    site = next((install / 'wmm_msgs' / 'lib').glob('python3*/site-packages'))
    env = dict(os.environ, PYTHONPATH=f'{site}{os.pathsep}{os.environ.get("PYTHONPATH", "")}',
               LD_LIBRARY_PATH=f'{install / "wmm_msgs" / "lib"}{os.pathsep}{os.environ.get("LD_LIBRARY_PATH", "")}')
    code = ('import wmm_msgs.msg as m, sys; '
            'assert m.__file__.startswith(sys.argv[1]), m.__file__; print(m.TrackingError().valid)')
    r = subprocess.run([sys.executable, '-c', code, str(site)], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == 'False', r.stderr
    # the robot's build ships only what runs on the robot and in the simulation (issue 12): no
    # module called `testing`, none of the test-only modules, nothing that imports the test support
    shipped = [p for pkg in PACKAGES[1:] for p in (install / pkg / 'lib').glob(f'python3*/site-packages/{pkg}/**/*.py')]
    assert len(shipped) > 20, shipped
    assert_ships_no_test_code(shipped)


TEST_ONLY_MODULES = {'pytest_plugin', 'launch_files', 'ros2_cli', 'lockstep_probe', 'graph_probe', 'conftest'}


def assert_ships_no_test_code(files) -> None:
    """No module of ``files`` is named testing/test_*/a test-only module or imports test tooling."""
    import ast
    bad = []
    for f in files:
        parts = set(Path(f).with_suffix('').parts)
        if 'testing' in parts or 'test' in parts or parts & TEST_ONLY_MODULES or Path(f).stem.startswith('test_'):
            bad.append(f'{f}: test-only module')
            continue
        for node in ast.walk(ast.parse(Path(f).read_text(), str(f))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
            for n in names:
                if n.split('.')[0] in ('pytest', 'wmm_test_support') or '.testing' in n:
                    bad.append(f'{f}: imports {n}')
    assert not bad, 'shipped with the robot packages:\n' + '\n'.join(bad)


def test_source_packages_hold_no_test_code():
    """The same rule on the packages' sources (what --symlink-install and find_packages() ship), fast."""
    from setuptools import find_packages
    files = []
    for pkg in PACKAGES[1:]:
        for sub in find_packages(where=str(ROOT / pkg), exclude=['test', 'test.*']):
            files += sorted((ROOT / pkg / sub.replace('.', '/')).glob('*.py'))
    assert len(files) > 20
    assert_ships_no_test_code(files)
