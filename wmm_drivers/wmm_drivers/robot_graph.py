"""The robot graph as NodeSpecs: five board drivers (touch, joints, base, arm, weld), both controllers and the
weld supervisor (ROS-free).

``launch/robot.launch.py`` turns :func:`robot_specs` into launch_ros Node actions; tests check the
list against the topic contract. Parameters: each driver gets ``config/robot.yaml``; the controllers
get ``wmm_control/config/<profile>.yaml`` and then ``robot.yaml`` (robot-side trigger/rate/timeouts,
later files win). The base driver's wheel geometry is taken from the profile so odometry (Eq. 2-7)
and the controllers use the same r and b.
"""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

from wmm_control import topics
from wmm_control.graph_spec import NodeSpec, in_namespace

PACKAGE = 'wmm_drivers'
DRIVERS = topics.ROBOT_DRIVERS


def config_path(name: str = 'robot.yaml') -> Path:
    """``config/<name>``: the source tree's (symlink install) or the installed share copy."""
    candidate = Path(__file__).resolve().parents[1] / 'config' / name
    if candidate.is_file():
        return candidate
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(PACKAGE)) / 'config' / name


def driver_specs(robot_config: Optional[str] = None, profile: str = 'production',
                 autostart: Optional[bool] = None) -> List[NodeSpec]:
    """NodeSpecs of the five drivers (``autostart`` None: as robot.yaml says)."""
    from wmm_control.params import load_profile
    geometry = load_profile(profile).geometry
    cfg = str(robot_config or config_path())
    specs = []
    for name in DRIVERS:
        params = {} if autostart is None else {'autostart': bool(autostart)}
        if name == topics.BASE_DRIVER:
            params.update({'calibration.wheel_radius': float(geometry.r),
                           'calibration.half_track': float(geometry.b)})
        specs.append(NodeSpec(PACKAGE, name, name, parameters=params, params_files=(cfg,)))
    return specs


def config_entry(config: dict, node_name: str) -> dict:
    """The ``ros__parameters`` entry of ``node_name`` in a loaded robot.yaml (key ``/**/<node>``)."""
    return config['/**/' + node_name]['ros__parameters']


def robot_specs(profile: str = 'production', robot_config: Optional[str] = None,
                autostart: Optional[bool] = None, control_rate_hz: Optional[float] = None,
                namespace: str = '') -> List[NodeSpec]:
    """Drivers + controllers + the weld supervisor for the robot PC (trigger: timer, wall clock), in the
    robot's ``namespace`` ('' = root). robot.yaml sets ``require_cycle: true``: nothing moves and no arc
    is struck until an operator's Weld goal."""
    from dataclasses import replace
    from wmm_control.nodes.specs import controller_specs, weld_supervisor_spec
    cfg = str(robot_config or config_path())
    controllers = [replace(s, params_files=(*s.params_files, cfg))
                   for s in controller_specs(profile=profile, trigger='timer', use_sim_time=False,
                                             control_rate_hz=control_rate_hz)]
    supervisor = replace(weld_supervisor_spec(profile=profile), params_files=(cfg,))
    return in_namespace(driver_specs(cfg, profile, autostart) + controllers + [supervisor], namespace)
