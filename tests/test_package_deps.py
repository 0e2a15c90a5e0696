"""Every module a package's code imports is declared in its package.xml, so `rosdep install` and
`colcon build` on the robot PC (/opt/ros/jazzy) give the nodes what they import."""
import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ('wmm_control', 'wmm_drivers', 'wmm_sim')
# import name -> rosdep key, for what is not a ROS package of the same name
PYTHON_KEYS = {'numpy': 'python3-numpy', 'yaml': 'python3-yaml', 'serial': 'python3-serial',
               'matplotlib': 'python3-matplotlib', 'pytest': 'python3-pytest'}
# no rosdep key on Ubuntu 24.04: installed, pinned, by make setup from requirements/python.txt
PIP_ONLY = {'mcap', 'mcap_ros2', 'foxglove'}
# optional extras, imported only when asked for and never on the robot: make sim --sweep --cluster's Dask
# client (requirements/sweep.txt; a clear message when it is missing)
OPTIONAL = {'distributed'}
OWN = set(PACKAGES) | {'wmm_msgs'}


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (a.name.split('.')[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module.split('.')[0]


def _declared(pkg: str):
    root = ET.parse(ROOT / pkg / 'package.xml').getroot()
    run = {e.text for e in root if e.tag in ('depend', 'exec_depend')}
    test = {e.text for e in root if e.tag == 'test_depend'}
    return run, test


@pytest.mark.parametrize('pkg', PACKAGES)
def test_every_import_is_a_declared_dependency(pkg):
    run, test = _declared(pkg)
    missing = set()
    files = [p for p in (ROOT / pkg / pkg).rglob('*.py')] + list((ROOT / pkg / 'launch').glob('*.py'))
    assert files
    for f in files:
        for name in _imports(f):
            if name in sys.stdlib_module_names or name in PIP_ONLY or name in OPTIONAL or name == pkg:
                continue
            key = PYTHON_KEYS.get(name, name)
            declared = run      # test-only code lives in test_support/, outside the packages
            if key not in declared and not (name in OWN and name in run):
                missing.add(f'{key} (imported by {f.relative_to(ROOT)})')
    assert not missing, f'{pkg}/package.xml lacks: ' + '; '.join(sorted(missing))
