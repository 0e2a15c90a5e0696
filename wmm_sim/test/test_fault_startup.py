"""Fault matrix, start-up: invalid parameters given at start (command line and parameter files).

A node must refuse them before it does anything: exactly one line '<exe>: <what is wrong>' naming
the parameter or the file, a non-zero exit code, no traceback. All processes of a row start at once
(start-up is the slow part) and exit by themselves.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from wmm_control import topics
from wmm_test_support.process_checks import one_error_line

pytestmark = [pytest.mark.graph, pytest.mark.timeout(120)]
MANIP, PLAT = topics.MANIPULATOR_CONTROLLER, topics.PLATFORM_CONTROLLER

BAD_ARGS = [     # (package, exe, node name, -p values, words the one line must contain)
    ('wmm_control', MANIP, MANIP, {'manipulator.k1': -1.0}, ('manipulator.k1', 'out of range')),
    ('wmm_control', PLAT, PLAT, {'control_rate_hz': 0.0}, ('control_rate_hz',)),
    ('wmm_control', PLAT, PLAT, {'platform.k6': 'abc'}, ('platform.k6', 'type')),
    ('wmm_drivers', 'base_driver', topics.BASE_DRIVER, {'max_wheel_torque': -1.0}, ('max_wheel_torque',)),
    ('wmm_drivers', 'arm_driver', topics.ARM_DRIVER, {'max_joint_rate': 'fast'}, ('max_joint_rate',)),
]


@pytest.mark.fault_matrix(fault='invalid parameters at start (-p: negative gain, rate 0, wrong type)',
                          checked='controllers and drivers: one clear line naming the parameter, exit '
                                  'non-zero, no traceback')
def test_invalid_parameters_at_start(ros_graph):
    procs = [(ros_graph.start(pkg, exe, name=name, params=values, label=f'{exe}_{i}'), exe, words)
             for i, (pkg, exe, name, values, words) in enumerate(BAD_ARGS)]
    for proc, exe, words in procs:
        one_error_line(proc, exe, *words)


def _files(tmp: Path, node: str, key: str, value: str):
    malformed = tmp / f'{node}_malformed.yaml'
    malformed.write_text(f'{node}:\n  ros__parameters:\n    {key}: [1.0, 2.0\n')
    out_of_range = tmp / f'{node}_range.yaml'
    out_of_range.write_text(f'{node}:\n  ros__parameters:\n    {key}: {value}\n')
    no_section = tmp / f'{node}_nosection.yaml'
    no_section.write_text(f'{node}:\n  {key}: 1.0\n')
    return [(malformed, ('malformed YAML', 'line', str(malformed))),
            (out_of_range, (key, 'out of range')),
            (no_section, ('ros__parameters', str(no_section)))]


@pytest.mark.fault_matrix(fault='malformed / out-of-range parameter file at start (controller and driver)',
                          checked='validated before use: one clear line naming the file (and line) or the '
                                  'parameter, exit non-zero, no traceback')
def test_bad_params_files(ros_graph, tmp_path):
    cases = []
    for pkg, exe, key, value in (('wmm_control', MANIP, 'manipulator.k1', '-5.0'),
                                 ('wmm_drivers', 'base_driver', 'max_wheel_torque', '-5.0')):
        node = exe if pkg == 'wmm_control' else topics.BASE_DRIVER
        for i, (path, words) in enumerate(_files(tmp_path, node, key, value)):
            cases.append((ros_graph.start(pkg, exe, name=node, params_files=[str(path)], label=f'{exe}_{i}'),
                          exe, words))
    for proc, exe, words in cases:
        one_error_line(proc, exe, *words)
