"""The WMM robot: four board drivers (lifecycle nodes) + manipulator and platform controllers.

    ros2 launch wmm_drivers robot.launch.py profile:=production autostart:=true

Nodes come from ``wmm_drivers.robot_graph.robot_specs`` (NodeSpecs shared with the tests); driver
parameters from ``config/robot.yaml``, controller parameters from ``wmm_control/config/<profile>.yaml``
then ``robot.yaml`` (a launch argument left empty keeps the file's value). With ``autostart:=false`` the drivers wait unconfigured for
``ros2 lifecycle set /<driver> configure`` / ``activate``. Needs launch / launch_ros (robot PC); on
machines without them this file still imports, and generate_launch_description() says what is missing.
"""
from wmm_control.graph_spec import launch_description

ARGUMENTS = (
    ('profile', 'production', 'control profile: paper | production (wmm_control/config/<profile>.yaml)'),
    ('robot_config', '', 'driver parameter file (default: wmm_drivers/config/robot.yaml)'),
    ('autostart', '', 'true: drivers configure+activate by themselves; false: use the lifecycle services; '
                      'empty: as the robot config says (robot.yaml: true)'),
    ('control_rate_hz', '100.0', 'controller rate [Hz], 50..1000'),
    ('namespace', '', "the robot's namespace: every node, topic, service and parameter under /NAME "
                      '(empty: the root namespace, the names of the README)'),
)


def specs_from(value: dict):
    """The robot's NodeSpecs (drivers + controllers) for the launch arguments' values."""
    from wmm_drivers.robot_graph import robot_specs
    return robot_specs(profile=value['profile'], robot_config=value['robot_config'] or None,
                       autostart=(value['autostart'].lower() in ('true', '1', 'yes')
                                  if value['autostart'].strip() else None),
                       control_rate_hz=float(value['control_rate_hz']), namespace=value['namespace'])


def generate_launch_description():
    return launch_description(ARGUMENTS, specs_from, 'robot.launch.py')
