"""Start both WMM controllers (manipulator_controller, platform_controller) with one control profile.

    ros2 launch wmm_control controllers.launch.py profile:=production trigger:=timer use_sim_time:=false

The nodes come from ``wmm_control.nodes.specs.controller_specs`` (the same NodeSpecs the sim runner
uses); ``config/<profile>.yaml`` is their params file. Needs launch / launch_ros (robot PC); on machines
without them this file still imports, and generate_launch_description() says what is missing.
"""
from wmm_control.graph_spec import launch_description

ARGUMENTS = (
    ('profile', 'production', 'control profile: paper | production (config/<profile>.yaml)'),
    ('trigger', 'timer', "timer (robot, real time) | synced (lockstep with the simulation)"),
    ('use_sim_time', 'false', 'use /clock'),
    ('control_rate_hz', '100.0', 'control rate in timer mode [Hz], 50..1000'),
    ('namespace', '', "the robot's namespace (empty: root)"),
)


def specs_from(value: dict):
    """The two controllers' NodeSpecs for the launch arguments' values."""
    from wmm_control.graph_spec import in_namespace
    from wmm_control.nodes.specs import controller_specs
    return in_namespace(controller_specs(profile=value['profile'], trigger=value['trigger'],
                                         use_sim_time=value['use_sim_time'].lower() in ('true', '1', 'yes'),
                                         control_rate_hz=float(value['control_rate_hz'])), value['namespace'])


def generate_launch_description():
    return launch_description(ARGUMENTS, specs_from, 'controllers.launch.py')
