"""The two controller nodes as ROS-free :class:`~wmm_control.graph_spec.NodeSpec` s (launch files, sim runner).

``controllers.launch.py`` turns these into ``launch_ros`` actions; ``wmm_sim.graph`` and the robot graph
may reuse them so the controllers' parameters are written once.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional

from wmm_control import topics
from wmm_control.graph_spec import NodeSpec

PACKAGE = 'wmm_control'
TRIGGERS = ('timer', 'synced')
EXECUTORS = ('events', 'single')


def config_path(profile: str) -> Path:
    """``config/<profile>.yaml``: the source tree's (symlink install) or the installed share copy."""
    here = Path(__file__).resolve()
    candidate = here.parents[2] / 'config' / f'{profile}.yaml'
    if candidate.is_file():
        return candidate
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(PACKAGE)) / 'config' / f'{profile}.yaml'


def controller_specs(profile: str = 'production', trigger: str = 'timer', use_sim_time: bool = False,
                     control_rate_hz: Optional[float] = None, input_timeout_s: Optional[float] = None,
                     extra_parameters: Optional[Dict[str, object]] = None,
                     with_params_file: bool = True) -> List[NodeSpec]:
    """NodeSpecs of manipulator_controller and platform_controller for ``profile``.

    The profile's YAML (``config/<profile>.yaml``) is passed as params file when it exists; explicit
    parameters (``profile``, ``trigger``, ...) come after it and therefore win.
    """
    if trigger not in TRIGGERS:
        raise ValueError(f'trigger must be one of {TRIGGERS}, got {trigger!r}')
    params: Dict[str, object] = {'profile': profile, 'trigger': trigger, 'use_sim_time': bool(use_sim_time)}
    if control_rate_hz is not None:
        params['control_rate_hz'] = float(control_rate_hz)
    if input_timeout_s is not None:
        params['input_timeout_s'] = float(input_timeout_s)
    params.update(extra_parameters or {})
    files: tuple = ()
    if with_params_file:
        path = config_path(profile)
        if path.is_file():
            files = (str(path),)
    return [NodeSpec(PACKAGE, exe, exe, parameters=dict(params), params_files=files)
            for exe in (topics.MANIPULATOR_CONTROLLER, topics.PLATFORM_CONTROLLER)]


def weld_supervisor_spec(profile: str = 'production', use_sim_time: bool = False, schedule_file: str = '',
                         seam_length: float = 0.0,
                         extra_parameters: Optional[Dict[str, object]] = None) -> NodeSpec:
    """NodeSpec of weld_supervisor (for the launch graphs; ``schedule_file`` '' = the installed
    config/weld_schedules.yaml; ``seam_length`` the expected distance to the seam's end, 0 = unknown)."""
    params: Dict[str, object] = {'profile': profile, 'use_sim_time': bool(use_sim_time),
                                 'seam_length': float(seam_length)}
    if schedule_file:             # '' cannot be written as '-p name:=': unset = the node's default ('')
        params['schedule_file'] = str(schedule_file)
    params.update(extra_parameters or {})
    return NodeSpec(PACKAGE, topics.WELD_SUPERVISOR, topics.WELD_SUPERVISOR, parameters=params)
