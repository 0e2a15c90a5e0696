"""build_node(): a node whose constructor raises is destroyed before the error goes on, in order,
not left to the garbage collector after rclpy's shutdown."""
import pytest

from wmm_control.nodes.common import ConfigError, build_node


@pytest.fixture
def context():
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _destroyed(node) -> bool:
    from rclpy.exceptions import InvalidHandle
    try:
        node.get_name()
    except InvalidHandle:
        return True
    return False


@pytest.mark.graph
def test_a_constructor_that_raises_leaves_its_node_destroyed(context):
    from rclpy.node import Node
    from std_msgs.msg import Header
    made = []

    class Refuses(Node):
        def __init__(self, **kw):
            super().__init__('wmm_build_node_refuses', **kw)
            made.append(self)
            self.create_publisher(Header, '/wmm_test/build_node', 10)
            raise ConfigError('parameter x: refused')

    with pytest.raises(ConfigError, match='parameter x: refused'):
        build_node(Refuses, context=context)
    (node,) = made
    assert _destroyed(node) and list(node.publishers) == []


@pytest.mark.graph
def test_a_real_controller_refusing_its_profile_is_destroyed_and_the_error_is_the_config_error(context,
                                                                                             monkeypatch):
    from rclpy.parameter import Parameter
    from wmm_control.nodes import common
    from wmm_control.nodes.manipulator_controller import ManipulatorControllerNode
    made = []
    declare_all = common.ControllerNode._declare_all

    def recording(self, *a):
        made.append(self)
        return declare_all(self, *a)

    monkeypatch.setattr(common.ControllerNode, '_declare_all', recording)
    with pytest.raises(ConfigError, match="profile = 'lab'"):
        build_node(ManipulatorControllerNode, context=context,
                   parameter_overrides=[Parameter('profile', value='lab')])
    (node,) = made
    assert _destroyed(node)


@pytest.mark.graph
def test_the_weld_supervisor_refusing_a_parameter_before_its_action_server_is_destroyed(context, monkeypatch):
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from wmm_control.nodes.weld_supervisor import WeldSupervisorNode
    made = []
    node_init = Node.__init__

    def recording(self, *a, **kw):
        node_init(self, *a, **kw)
        made.append(self)

    monkeypatch.setattr(Node, '__init__', recording)
    with pytest.raises(ConfigError, match='trigger'):
        build_node(WeldSupervisorNode, context=context, parameter_overrides=[Parameter('trigger', value='never')])
    (node,) = made
    assert not hasattr(node, '_server') and _destroyed(node)


@pytest.mark.graph
def test_a_constructor_that_succeeds_returns_its_live_node(context):
    from rclpy.node import Node
    node = build_node(Node, 'wmm_build_node_ok', context=context)
    assert not _destroyed(node) and node.get_name() == 'wmm_build_node_ok'
    node.destroy_node()


def test_a_failure_inside_node_init_itself_is_raised_unchanged():
    class Broken:
        def __init__(self):
            raise RuntimeError('rcl: context is not valid')

        def destroy_node(self):
            raise AttributeError('nothing was made')

    with pytest.raises(RuntimeError, match='context is not valid'):
        build_node(Broken)
