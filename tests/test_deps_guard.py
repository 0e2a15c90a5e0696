"""An installed executable started without one of its dependencies prints ONE line naming the package
and the command that installs it, exit 1, no traceback (issue 17). The module is made unimportable with
a sitecustomize shim on PYTHONPATH that blocks it."""
import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from wmm_control import deps

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('wmm_control', 'wmm_drivers', 'wmm_sim')

BLOCKER = '''
import os, sys
class _Block:
    names = set(os.environ.get('WMM_TEST_BLOCK', '').split(','))
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in self.names:
            raise ModuleNotFoundError(f'No module named {name!r}', name=name)
        return None
sys.meta_path.insert(0, _Block())
'''


def _run_blocked(tmp_path, package, executable, block, *args):
    from wmm_sim.process_graph import executable_path
    (tmp_path / 'sitecustomize.py').write_text(BLOCKER)
    env = dict(os.environ, WMM_TEST_BLOCK=block,
               PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get('PYTHONPATH', '')]))
    return subprocess.run([sys.executable, str(executable_path(package, executable)), *args],
                          capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)


@pytest.mark.parametrize('package, executable, block, names, how', [
    ('wmm_sim', 'player', 'mcap', "'mcap'", deps.PIP_COMMAND),
    ('wmm_sim', 'recorder', 'mcap_ros2', "'mcap-ros2-support'", deps.PIP_COMMAND),
    ('wmm_sim', 'plot_bag', 'matplotlib', 'python3-matplotlib', deps.ROSDEP_COMMAND),
    ('wmm_drivers', 'base_driver', 'serial', 'python3-serial', deps.ROSDEP_COMMAND),
    ('wmm_drivers', 'check', 'yaml', 'python3-yaml', deps.ROSDEP_COMMAND),
    ('wmm_control', 'manipulator_controller', 'rclpy', "'rclpy'", deps.ROS_COMMAND),
])
def test_missing_dependency_is_one_line_and_exit_1(tmp_path, package, executable, block, names, how):
    proc = _run_blocked(tmp_path, package, executable, block, str(ROOT / 'bags' / 'sample'))
    assert proc.returncode == 1, (proc.returncode, proc.stdout, proc.stderr)
    assert 'Traceback' not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f'{package} {executable}: ') and names in lines[0] and how in lines[0], lines[0]
    assert 'is not installed; install it with:' in lines[0]


def test_the_shim_blocks_only_what_it_names(tmp_path):
    """The test above is not vacuous: with nothing blocked the player gets past its imports (it fails
    later, on its arguments, with its own message)."""
    proc = _run_blocked(tmp_path, 'wmm_sim', 'player', 'no_such_module_here', '--help')
    assert proc.returncode == 0, proc.stderr
    assert 'usage' in proc.stdout.lower()


def _console_scripts(pkg):
    text = (ROOT / pkg / 'setup.py').read_text()
    return re.findall(r"'(\w+) = ([\w.]+):(\w+)'", text)


@pytest.mark.parametrize('pkg', PACKAGES)
def test_every_console_script_runs_through_the_guard(pkg):
    scripts = _console_scripts(pkg)
    assert scripts
    tree = ast.parse((ROOT / pkg / pkg / 'entry_points.py').read_text())
    targets = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call) and node.value.func.id == 'entry':
            targets[node.targets[0].id] = node.value.args[0].value
    for name, module, attr in scripts:
        assert (module, attr) == (f'{pkg}.entry_points', name), f'{name} bypasses {pkg}.entry_points'
        assert name in targets, name
        mod, func = targets[name].split(':')
        src = ROOT / pkg / Path(*mod.split('.')).with_suffix('.py')
        assert src.is_file(), targets[name]
        defs = {n.name for n in ast.parse(src.read_text()).body if isinstance(n, ast.FunctionDef)}
        assert func in defs, targets[name]
    assert set(targets) == {n for n, _, _ in scripts}


def _pins(path):
    return {ln.split('==')[0].lower(): ln.strip() for ln in path.read_text().splitlines()
            if ln.strip() and not ln.startswith('#')}


def test_robot_pc_requirements_are_the_pip_only_packages_pinned_as_everywhere():
    robot = _pins(ROOT / 'requirements' / 'robot-pc.txt')
    every = _pins(ROOT / 'requirements' / 'python.txt')
    assert set(robot) == {'mcap', 'mcap-ros2-support', 'foxglove-sdk'}
    for name, line in robot.items():
        assert every[name] == line
    # the same set the package.xml test exempts, and the command the README gives
    from importlib import util
    spec = util.spec_from_file_location('tpd', ROOT / 'tests' / 'test_package_deps.py')
    tpd = util.module_from_spec(spec)
    spec.loader.exec_module(tpd)
    assert tpd.PIP_ONLY == {'mcap', 'mcap_ros2', 'foxglove'}
    assert {deps.KNOWN[m][1] for m in tpd.PIP_ONLY} == {deps.PIP_COMMAND}
    assert deps.PIP_COMMAND.split(' (')[0] in (ROOT / 'README.md').read_text()
