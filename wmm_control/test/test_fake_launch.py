"""The launch / launch_ros stand-ins refuse what the real packages refuse (so the launch-file tests
that use them can fail), and evaluate() starts what the opaque functions return."""
import pytest

from wmm_test_support import fake_launch as FL

pytestmark = pytest.mark.skipif(FL.have_launch(), reason='real launch installed: the stand-ins are not used')


def test_node_refuses_what_launch_ros_refuses(tmp_path):
    params_file = tmp_path / 'p.yaml'
    params_file.write_text('/**:\n  ros__parameters: {}\n')
    ok = FL.Node(package='p', executable='e', name='n', parameters=[str(params_file), {'a': 1.0, 'g': {'k': [1, 2]}}],
                 remappings=[('/a', '/b')], output='screen', emulate_tty=True)
    assert ok.parameters[1] == {'a': 1.0, 'g': {'k': [1, 2]}}
    for bad in ({'a': None}, {'a': [1, 'x']}, {'a': []}, {1: 2}, {'a': object()}):
        with pytest.raises(TypeError):
            FL.Node(executable='e', name='n', parameters=[bad])
    with pytest.raises(FileNotFoundError):
        FL.Node(executable='e', name='n', parameters=[str(tmp_path / 'absent.yaml')])
    with pytest.raises(TypeError):
        FL.Node(executable='e', remappings=[['/a', '/b']])
    with pytest.raises(TypeError):
        FL.Node(executable='e', paramters=[])          # a misspelt keyword is an error, as with launch_ros
    with pytest.raises(TypeError):
        FL.Node(package='p')                           # executable is required


def test_evaluate_applies_defaults_values_and_refuses_unknown_arguments():
    import sys
    before = {n: sys.modules.get(n) for n in ('launch', 'launch.actions', 'launch_ros', 'launch_ros.actions')}
    with FL.launch_modules():
        from launch import LaunchDescription
        from launch.actions import DeclareLaunchArgument, OpaqueFunction
        from launch.substitutions import LaunchConfiguration
        from launch_ros.actions import Node

        def nodes(context):
            return [Node(executable=LaunchConfiguration('exe').perform(context),
                         name=LaunchConfiguration('name').perform(context))]
        ld = LaunchDescription([DeclareLaunchArgument('exe', default_value='a'),
                                DeclareLaunchArgument('name'), OpaqueFunction(function=nodes)])
        assert [n.executable for n in FL.evaluate(ld, {'name': 'x'})] == ['a']
        assert [n.executable for n in FL.evaluate(ld, {'name': 'x', 'exe': 'b'})] == ['b']
        with pytest.raises(RuntimeError, match="'name' was not provided"):
            FL.evaluate(ld, {})
        with pytest.raises(KeyError, match='not a launch argument'):
            FL.evaluate(ld, {'name': 'x', 'nmae': 'y'})
    assert {n: sys.modules.get(n) for n in before} == before        # the stand-ins are gone again
