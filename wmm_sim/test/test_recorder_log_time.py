"""The recorder's log time on sim time (use_sim_time: true; make sim's recorder logs the receive stamps):
its clock when the message is stored, through every change of the clock (forward, back), and still sim
time when use_sim_time is asked to change while recording (refused)."""
import rclpy
from builtin_interfaces.msg import Time
from rclpy.context import Context
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from wmm_sim.bag.definitions import full_message_definition
from wmm_sim.bag.reader import BagReader
from wmm_sim.nodes.recorder import Recorder

NS = 1_000_000_000


def test_log_time_follows_every_sim_clock_change(tmp_path):
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        rec = Recorder(output=str(tmp_path / 'bag'), topics=[], context=ctx, node_name='wmm_test_recorder',
                       parameter_overrides=[Parameter('use_sim_time', value=True),
                                            Parameter('writer_process', value=False)])
        rec.writer.add_topic('/t', 'std_msgs/msg/Bool', [], definition=full_message_definition('std_msgs/msg/Bool'))
        rec._received['/t'] = 0
        store = rec._stamped_store('/t', '/t')
        source = rec._time_source
        expected = []
        for sec, nsec, n in ((1, 0, 2), (2, 5, 1), (0, 7, 2), (3, 0, 1)):    # forward, forward, back, forward
            source.clock_callback(Clock(clock=Time(sec=sec, nanosec=nsec)))
            for _ in range(n):
                store(b'\x00\x01\x00\x00\x01', None, 123)
                expected.append(sec * NS + nsec)
        rec.set_parameters([Parameter('use_sim_time', value=False)])   # refused while recording: still sim time
        store(b'\x00\x01\x00\x00\x01', None, 123)
        expected.append(3 * NS)
        rec.close()
        rec.destroy_node()
        got = [m.log_time_ns for m in BagReader(tmp_path / 'bag').messages()]
        assert got == expected
        assert rec._received['/t'] == len(expected)
    finally:
        rclpy.try_shutdown(context=ctx)
