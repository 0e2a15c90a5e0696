"""A ROS-free description of a node graph, shared by launch files and the process runner.

``make sim`` (wmm_sim.run_sim) starts a list of :class:`NodeSpec` as processes; ``sim.launch.py`` and
``robot.launch.py`` turn the same list into ``launch_ros.actions.Node`` actions with
:func:`to_launch_node`. So the graph is written once (wmm_sim.graph, wmm_drivers.robot_graph).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Sequence, Tuple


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

    def ros_arguments(self) -> List[str]:
        from wmm_control.testing.graph import ros_args
        return ros_args(self.name, self.parameters, self.params_files, self.remaps)


def to_launch_node(spec: NodeSpec, extra_parameters: Sequence[dict] = ()):
    """A ``launch_ros.actions.Node`` for ``spec`` (only on machines with launch_ros)."""
    from launch_ros.actions import Node
    params: list = [*spec.params_files, dict(spec.parameters), *extra_parameters]
    return Node(package=spec.package, executable=spec.executable, name=spec.name,
                parameters=params, remappings=list(spec.remaps.items()),
                arguments=list(spec.arguments), output='screen', emulate_tty=True)
