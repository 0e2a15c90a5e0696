"""The WMM robot: four board drivers (lifecycle nodes) + manipulator and platform controllers.

    ros2 launch wmm_drivers robot.launch.py profile:=production autostart:=true

Nodes come from ``wmm_drivers.robot_graph.robot_specs`` (NodeSpecs shared with the tests); driver
parameters from ``config/robot.yaml``, controller parameters from ``wmm_control/config/<profile>.yaml``
then ``robot.yaml``. With ``autostart:=false`` the drivers wait unconfigured for
``ros2 lifecycle set /<driver> configure`` / ``activate``. Needs launch / launch_ros (robot PC); on
machines without them this file still imports, and generate_launch_description() says what is missing.
"""
try:
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    HAVE_LAUNCH = True
except ImportError:  # launch is not installable here (PyPI ROS); the robot PC has it
    HAVE_LAUNCH = False

ARGUMENTS = (
    ('profile', 'production', 'control profile: paper | production (wmm_control/config/<profile>.yaml)'),
    ('robot_config', '', 'driver parameter file (default: wmm_drivers/config/robot.yaml)'),
    ('autostart', 'true', 'drivers configure+activate by themselves (false: use the lifecycle services)'),
    ('control_rate_hz', '100.0', 'controller rate [Hz], 50..1000'),
)


def _nodes(context, *args, **kwargs):
    from wmm_control.graph_spec import to_launch_node
    from wmm_drivers.robot_graph import robot_specs
    value = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    specs = robot_specs(profile=value['profile'], robot_config=value['robot_config'] or None,
                        autostart=value['autostart'].lower() in ('true', '1', 'yes'),
                        control_rate_hz=float(value['control_rate_hz']))
    return [to_launch_node(spec) for spec in specs]


def generate_launch_description():
    if not HAVE_LAUNCH:
        raise RuntimeError('robot.launch.py needs the ROS 2 launch and launch_ros packages')
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=desc)
         for name, default, desc in ARGUMENTS]
        + [OpaqueFunction(function=_nodes)])
