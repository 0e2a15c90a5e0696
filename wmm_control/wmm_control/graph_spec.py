"""A ROS-free description of a node graph, shared by launch files and the process runner.

``make sim`` (wmm_sim.run_sim) starts a list of :class:`NodeSpec` as processes; ``sim.launch.py`` and
``robot.launch.py`` turn the same list into ``launch_ros.actions.Node`` actions with
:func:`to_launch_node`. So the graph is written once (wmm_sim.graph, wmm_drivers.robot_graph).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple


@dataclass(frozen=True)
class NodeSpec:
    """One node of a graph: what ``ros2 run package executable --ros-args ...`` would start."""

    package: str
    executable: str
    name: str
    parameters: Dict[str, object] = field(default_factory=dict)
    params_files: Tuple[str, ...] = ()
    remaps: Dict[str, str] = field(default_factory=dict)
    arguments: Tuple[str, ...] = ()      # plain CLI arguments before --ros-args
    required: bool = True                # the graph is broken if this node dies
    namespace: str = ''                  # the robot's namespace ('' = root: the README's names)

    def ros_arguments(self) -> List[str]:
        return ros_args(self.name, self.parameters, self.params_files, self.remaps, namespace=self.namespace)


def in_namespace(specs: Sequence[NodeSpec], namespace: str, remaps: Optional[Dict[str, str]] = None) -> List[NodeSpec]:
    """``specs`` moved into the robot namespace ``namespace`` (validated; '' keeps them), plus ``remaps``."""
    from dataclasses import replace
    from wmm_control.topics import normalize_namespace
    ns = normalize_namespace(namespace)
    return [replace(s, namespace=ns, remaps={**s.remaps, **(remaps or {})}) for s in specs]


def ros_args(name: Optional[str] = None, params: Optional[Dict[str, object]] = None,
             params_files: Sequence[str] = (), remaps: Optional[Dict[str, str]] = None,
             log_level: Optional[str] = None, namespace: str = '') -> List[str]:
    """``--ros-args`` for a node: ``-r __node:=``, ``-r __ns:=``, ``-p k:=v``, ``--params-file``,
    ``-r from:=to``."""
    args: List[str] = ['--ros-args']
    if name:
        args += ['-r', f'__node:={name}']
    if namespace:
        args += ['-r', f'__ns:={namespace}']
    for f in params_files:
        args += ['--params-file', str(f)]
    for key, value in (params or {}).items():
        args += ['-p', f'{key}:={_param_literal(value)}']
    for src, dst in (remaps or {}).items():
        args += ['-r', f'{src}:={dst}']
    if log_level:
        args += ['--log-level', log_level]
    return args


def _param_literal(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_param_literal(v) for v in value) + ']'
    return str(value)


def launch_description(arguments: Sequence[Tuple[str, str, str]], specs_from: Callable[[Dict[str, str]], Sequence[NodeSpec]],
                       launch_file: str):
    """The ``LaunchDescription`` of a WMM launch file: one ``DeclareLaunchArgument`` per
    ``(name, default, description)`` and an ``OpaqueFunction`` that turns the arguments' values (strings)
    into nodes with ``specs_from(values)`` and :func:`to_launch_node`. Written once for the three launch
    files; without launch / launch_ros (PyPI ROS) it says what is missing."""
    try:
        from launch import LaunchDescription
        from launch.actions import DeclareLaunchArgument, OpaqueFunction
        from launch.substitutions import LaunchConfiguration
    except ImportError:
        raise RuntimeError(f'{launch_file} needs the ROS 2 launch and launch_ros packages') from None

    def nodes(context, *args, **kwargs):
        values = {name: LaunchConfiguration(name).perform(context) for name, _, _ in arguments}
        return [to_launch_node(spec) for spec in specs_from(values)]

    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=desc) for name, default, desc in arguments]
        + [OpaqueFunction(function=nodes)])


def to_launch_node(spec: NodeSpec, extra_parameters: Sequence[dict] = ()):
    """A ``launch_ros.actions.Node`` for ``spec`` (only on machines with launch_ros)."""
    from launch_ros.actions import Node
    params: list = [*spec.params_files, dict(spec.parameters), *extra_parameters]
    if not (spec.params_files or spec.parameters or extra_parameters):
        params = []       # a process of several nodes (wmm_sim.composed): no process-wide parameters
    # name None: no process-wide '__node:=' (it would rename every node of a composed process)
    return Node(package=spec.package, executable=spec.executable, name=spec.name or None,
                namespace=spec.namespace or None, parameters=params, remappings=list(spec.remaps.items()),
                arguments=list(spec.arguments), output='screen', emulate_tty=True)
