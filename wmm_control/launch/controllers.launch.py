"""Start both WMM controllers (manipulator_controller, platform_controller) with one control profile.

    ros2 launch wmm_control controllers.launch.py profile:=production trigger:=timer use_sim_time:=false

The nodes come from ``wmm_control.nodes.specs.controller_specs`` (the same NodeSpecs the sim runner
uses); ``config/<profile>.yaml`` is their params file. Needs launch / launch_ros (robot PC); on machines
without them this file still imports, and generate_launch_description() says what is missing.
"""
try:
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    HAVE_LAUNCH = True
except ImportError:  # launch is not installable here (PyPI ROS); the robot PC has it
    HAVE_LAUNCH = False

ARGUMENTS = (
    ('profile', 'production', 'control profile: paper | production (config/<profile>.yaml)'),
    ('trigger', 'timer', "timer (robot, real time) | synced (lockstep with the simulation)"),
    ('use_sim_time', 'false', 'use /clock'),
    ('control_rate_hz', '100.0', 'control rate in timer mode [Hz], 50..1000'),
)


def _nodes(context, *args, **kwargs):
    from wmm_control.graph_spec import to_launch_node
    from wmm_control.nodes.specs import controller_specs
    value = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    specs = controller_specs(profile=value['profile'], trigger=value['trigger'],
                             use_sim_time=value['use_sim_time'].lower() in ('true', '1', 'yes'),
                             control_rate_hz=float(value['control_rate_hz']))
    return [to_launch_node(spec) for spec in specs]


def generate_launch_description():
    if not HAVE_LAUNCH:
        raise RuntimeError('controllers.launch.py needs the ROS 2 launch and launch_ros packages')
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=desc)
         for name, default, desc in ARGUMENTS]
        + [OpaqueFunction(function=_nodes)])
