"""Stand-ins for ``launch`` / ``launch_ros`` (not installable from PyPI), so the launch files' whole
description path runs in tests here, not only their import.

They keep the real constructors' signatures (keyword-only where the real ones are, no catch-all
``**kwargs`` beyond what ``ExecuteProcess`` takes), and ``Node`` checks its parameters the way
``launch_ros`` normalises them: a params file path or a dict of str / int / float / bool, homogeneous
lists of those, or nested dicts. So a launch file calling them wrongly fails here as it would on
the robot PC. On a machine with the real packages, :func:`launch_modules` yields those instead.

    with launch_modules() as fake:
        nodes = evaluate(mod.generate_launch_description(), {'profile': 'paper'})
"""
from __future__ import annotations

import contextlib
import sys
import types
from pathlib import Path
from typing import Dict, List, Optional

_NAMES = ('launch', 'launch.actions', 'launch.substitutions', 'launch_ros', 'launch_ros.actions')
_SCALARS = (str, int, float, bool)


class LaunchDescription:
    def __init__(self, initial_entities=None, *, deprecated_reason=None):
        self.entities = list(initial_entities or [])


class LaunchContext:
    def __init__(self, *, argv=None, noninteractive=False):
        self.launch_configurations: Dict[str, str] = {}


class DeclareLaunchArgument:
    def __init__(self, name, *, default_value=None, description=None, choices=None):
        if not isinstance(name, str) or not name:
            raise TypeError(f'DeclareLaunchArgument name must be a non-empty str, not {name!r}')
        if default_value is not None and not isinstance(default_value, str):
            raise TypeError(f'launch argument {name}: default_value must be a str, not {default_value!r}')
        self.name, self.default_value, self.description = name, default_value, description

    def execute(self, context):
        if self.name not in context.launch_configurations:
            if self.default_value is None:
                raise RuntimeError(f"Required launch argument '{self.name}' was not provided")
            context.launch_configurations[self.name] = self.default_value


class OpaqueFunction:
    def __init__(self, *, function, args=None, kwargs=None):
        if not callable(function):
            raise TypeError('OpaqueFunction function must be callable')
        self.function, self.args, self.kwargs = function, list(args or []), dict(kwargs or {})

    def execute(self, context):
        return self.function(context, *self.args, **self.kwargs)


class LaunchConfiguration:
    def __init__(self, variable_name, *, default=None):
        self.variable_name, self.default = variable_name, default

    def perform(self, context) -> str:
        if self.variable_name in context.launch_configurations:
            return context.launch_configurations[self.variable_name]
        if self.default is None:
            raise KeyError(f"launch configuration '{self.variable_name}' does not exist")
        return self.default


def _check_value(where: str, value) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f'{where}: parameter name {k!r} is not a str')
            _check_value(f'{where}.{k}', v)
    elif isinstance(value, (list, tuple)):
        kinds = {type(v) for v in value}
        if not value or len(kinds) != 1 or not issubclass(kinds.pop(), _SCALARS):
            raise TypeError(f'{where}: a list parameter must be non-empty and of one scalar type: {value!r}')
    elif not isinstance(value, _SCALARS):
        raise TypeError(f'{where}: {value!r} ({type(value).__name__}) is not a ROS parameter value')


class Node:
    def __init__(self, *, executable, package=None, name=None, namespace=None, exec_name=None, parameters=None,
                 remappings=None, ros_arguments=None, arguments=None, output='log', emulate_tty=False,
                 respawn=False, respawn_delay=None, additional_env=None, cwd=None):
        for p in parameters or []:
            if isinstance(p, (str, Path)):
                if not Path(p).is_file():
                    raise FileNotFoundError(f'node {name}: parameters file {p} does not exist')
            elif isinstance(p, dict):
                _check_value(f'node {name}', p)
            else:
                raise TypeError(f'node {name}: parameters entries are file paths or dicts, not {p!r}')
        for r in remappings or []:
            if not (isinstance(r, tuple) and len(r) == 2 and all(isinstance(x, str) for x in r)):
                raise TypeError(f'node {name}: a remapping is a (from, to) pair of str, not {r!r}')
        if output not in ('log', 'screen', 'both', 'own_log'):
            raise ValueError(f'node {name}: output={output!r}')
        self.package, self.executable, self.name, self.namespace = package, executable, name, namespace
        self.parameters, self.remappings = list(parameters or []), list(remappings or [])
        self.arguments = list(arguments or [])


def _fake_modules() -> Dict[str, types.ModuleType]:
    mods = {n: types.ModuleType(n) for n in _NAMES}
    mods['launch'].LaunchDescription = LaunchDescription
    mods['launch'].LaunchContext = LaunchContext
    mods['launch.actions'].DeclareLaunchArgument = DeclareLaunchArgument
    mods['launch.actions'].OpaqueFunction = OpaqueFunction
    mods['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    mods['launch_ros.actions'].Node = Node
    mods['launch'].actions, mods['launch'].substitutions = mods['launch.actions'], mods['launch.substitutions']
    mods['launch_ros'].actions = mods['launch_ros.actions']
    return mods


def have_launch() -> bool:
    """Whether the real launch and launch_ros packages are importable (the robot PC)."""
    try:   # names, not modules: a folder called launch/ on sys.path imports as an empty namespace package
        from launch import LaunchDescription  # noqa: F401
        from launch_ros.actions import Node  # noqa: F401
        return True
    except ImportError:
        return False


@contextlib.contextmanager
def launch_modules():
    """Yield True with the real launch / launch_ros importable, else False with the stand-ins installed
    in ``sys.modules`` for the duration (and removed again)."""
    if have_launch():
        yield True
        return
    saved = {n: sys.modules.get(n) for n in _NAMES}
    sys.modules.update(_fake_modules())
    try:
        yield False
    finally:
        for n, m in saved.items():
            if m is None:
                sys.modules.pop(n, None)
            else:
                sys.modules[n] = m


def evaluate(description, values: Optional[Dict[str, str]] = None) -> List:
    """What ``ros2 launch`` would start from ``description`` with the launch arguments ``values``
    (defaults for the rest): the entities its opaque functions return. Works with the real packages too."""
    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    context = LaunchContext()
    declared = [e for e in description.entities if isinstance(e, DeclareLaunchArgument)]
    names = {d.name for d in declared}
    unknown = set(values or {}) - names
    if unknown:
        raise KeyError(f'not a launch argument: {sorted(unknown)} (declared: {sorted(names)})')
    context.launch_configurations.update(values or {})
    for d in declared:
        d.execute(context)                      # the default where no value was given
    started = []
    for e in description.entities:
        if isinstance(e, OpaqueFunction):
            started += list(e.execute(context) or [])
    return started


def load_launch_file(path):
    """Import a ``*.launch.py`` file as a module (as ``ros2 launch`` does), after compiling it."""
    import importlib.util
    import py_compile
    py_compile.compile(str(path), doraise=True)
    spec = importlib.util.spec_from_file_location(Path(path).name.replace('.', '_'), path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def spec_summary(spec) -> tuple:
    """What a launch_ros Node built from a wmm_control.graph_spec.NodeSpec must carry."""
    params = [*spec.params_files, dict(spec.parameters)] if (spec.params_files or spec.parameters) else []
    return (spec.package, spec.executable, spec.name or None, spec.namespace or None, params,
            list(spec.remaps.items()), list(spec.arguments))


def node_summary(node: Node) -> tuple:
    """The same fields of a stand-in Node, to compare with :func:`spec_summary`."""
    return (node.package, node.executable, node.name, node.namespace, node.parameters, node.remappings,
            node.arguments)


def assert_launch_file_starts(mod, cases) -> None:
    """The checks every WMM launch file gets: without launch / launch_ros its description says what is
    missing; and for each ``(launch arguments, expected NodeSpecs)`` in ``cases`` it starts exactly those
    nodes (with the stand-ins here: package, executable, name, parameters, remappings, arguments, and
    every executable installed; with the real packages: as many nodes)."""
    import pytest
    from wmm_sim.process_graph import executable_path
    if not have_launch():
        with pytest.raises(RuntimeError, match='launch_ros'):
            mod.generate_launch_description()
    with launch_modules() as real:
        for args, expected in cases:
            nodes = evaluate(mod.generate_launch_description(), args)
            assert len(nodes) == len(expected)
            if not real:
                assert [node_summary(n) for n in nodes] == [spec_summary(s) for s in expected]
                assert all(executable_path(n.package, n.executable).is_file() for n in nodes)
