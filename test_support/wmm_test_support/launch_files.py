"""The WMM launch files' description path in tests, on the real ``launch`` / ``launch_ros`` (a sourced
ROS 2 Jazzy, or the ones ``scripts/install_ros2_cli.sh`` installs into the venv): what ``ros2 launch``
would start for given launch arguments, compared with the NodeSpecs. ``tests/test_ros2_cli.py`` starts
them for real.

    mod = load_launch_file(path)
    nodes = evaluate(mod.generate_launch_description(), {'profile': 'paper'})
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional


def have_launch() -> bool:
    """Whether the real launch and launch_ros packages are importable."""
    try:   # names, not modules: a folder called launch/ on sys.path imports as an empty namespace package
        from launch import LaunchDescription  # noqa: F401
        from launch_ros.actions import Node  # noqa: F401
        return True
    except ImportError:
        return False


def require_launch() -> None:
    """Skip the calling test without launch / launch_ros (fail in CI, where they are installed)."""
    import os
    import pytest
    if not have_launch():
        why = 'launch / launch_ros are not installed (scripts/install_ros2_cli.sh)'
        if os.environ.get('CI') == 'true':
            pytest.fail(why)
        pytest.skip(why)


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


def node_summary(node) -> tuple:
    """The fields of a launch_ros Node that :func:`spec_summary` has, but its parameters and remappings
    (substitutions there; ``ros2 launch`` of every file in tests/test_ros2_cli.py uses them for real)."""
    return (node.node_package, node.node_executable, node._Node__node_name, node._Node__node_namespace,
            [str(a) for a in node._Node__arguments or []])


def assert_launch_file_starts(mod, cases) -> None:
    """The checks every WMM launch file gets: for each ``(launch arguments, expected NodeSpecs)`` in
    ``cases`` it starts exactly those nodes (package, executable, name, namespace, arguments), every
    executable installed."""
    from wmm_sim.process_graph import executable_path
    require_launch()
    for args, expected in cases:
        nodes = evaluate(mod.generate_launch_description(), args)
        want = [spec_summary(s) for s in expected]
        assert [node_summary(n) for n in nodes] == [(*w[:4], [str(a) for a in w[6]]) for w in want]
        assert all(executable_path(n.node_package, n.node_executable).is_file() for n in nodes)
