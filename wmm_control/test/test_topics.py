"""The topic contract is complete and the README's topic table is the generated one."""
from pathlib import Path

from wmm_control import topics

README = Path(__file__).resolve().parents[2] / 'README.md'
REQUIRED = ['/wmm/touch_sensor/raw', '/wmm/tracking_error', '/wmm/joint_states', '/wmm/wheel_encoders',
            '/wmm/odom', '/wmm/arm/joint_velocity_cmd', '/wmm/base/wheel_torque_cmd', '/wmm/platform/motion',
            '/wmm/platform_error', '/diagnostics', '/clock']


def test_contract_has_every_required_topic_once():
    names = [t.name for t in topics.TOPICS]
    assert len(names) == len(set(names))
    assert set(REQUIRED) <= set(names)


def test_every_type_is_importable():
    for t in topics.TOPICS:
        cls = topics.message_class(t.type)
        assert cls.__name__ == t.type.rsplit('/', 1)[1]


def test_readme_generated_sections_are_current():
    from wmm_control import docgen
    text = README.read_text()
    for block in docgen.BLOCKS:
        begin, end = docgen.markers(block)
        assert begin in text and end in text, f'README lacks the generated {block}'
    assert docgen.render(text) == text, 'README is stale: run python -m wmm_control.docgen README.md'
    for t in topics.TOPICS:
        assert f'`{t.name}`' in text


def test_estop_reset_is_a_service_of_each_controller():
    from wmm_control.nodes.estop_reset import service_name
    assert topics.ESTOP_RESET.startswith('~/')            # node-private: never one name with two servers
    assert [topics.estop_reset_service(n) for n in topics.ESTOP_RESET_NODES] == [
        '/manipulator_controller/estop_reset', '/platform_controller/estop_reset']
    assert service_name('/robot1/platform_controller') == '/robot1/platform_controller/estop_reset'
    assert service_name('platform_controller') == 'platform_controller/estop_reset'   # our namespace


def test_local_names_follow_the_namespace_except_the_graph_wide_ones():
    assert topics.local(topics.WELD_ACTION) == 'wmm/weld'
    assert topics.local(topics.TRACKING_ERROR) == 'wmm/tracking_error'
    for name in (topics.DIAGNOSTICS, topics.CLOCK, '/shop/estop', 'wmm/weld', '~/reset'):
        assert topics.local(name) == name


def test_the_command_topics_are_those_that_reach_an_output_of_the_robot():
    assert set(topics.COMMAND_TOPICS) == {
        topics.ARM_JOINT_VELOCITY_CMD, topics.BASE_WHEEL_TORQUE_CMD, topics.PLATFORM_MOTION,
        topics.WELD_COMMAND, topics.CYCLE, topics.ESTOP, topics.SHOP_ESTOP}
    # every topic a driver of the robot subscribes to is a command topic
    for t in topics.TOPICS:
        if any(d in s for s in t.subscribers for d in topics.ROBOT_DRIVERS):
            assert t.command, t.name


def test_spec_topic_knows_the_contract_in_any_robot_namespace():
    assert topics.spec_topic(topics.WELD_COMMAND).name == topics.WELD_COMMAND
    assert topics.spec_topic('/r1/a' + topics.WELD_COMMAND).name == topics.WELD_COMMAND
    assert topics.spec_topic('wmm/estop').name == topics.ESTOP                 # relative: resolves under a namespace
    assert topics.spec_topic('/r1/clock').name == topics.CLOCK                 # a namespaced sim's clock
    assert topics.spec_topic('/r1/shop/estop') is None                         # global: in the root only
    assert topics.spec_topic('/r1' + topics.DIAGNOSTICS) is None
    for unknown in ('/x/wmm/weld/command_echo', '/1r' + topics.ESTOP, '/robot_description', '/wmm/weld'):
        assert topics.spec_topic(unknown) is None, unknown
    assert topics.is_command_topic('/r2' + topics.CYCLE) and not topics.is_command_topic('/r2' + topics.JOINT_STATES)
