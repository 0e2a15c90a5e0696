"""A driver process whose port cannot be opened says why on /diagnostics and in its log (issue 17):
here an unplugged board, whose udev symlink is left pointing at a tty that is gone."""
import os

import pytest

from wmm_control import topics
from wmm_test_support.graph_probe import DiagnosticsWatch as Diag
from wmm_test_support.graph_probe import wait_until

pytestmark = pytest.mark.graph

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402

FAST = {'reconnect_backoff_min_s': 0.1, 'reconnect_backoff_max_s': 0.5, 'diagnostics_period_s': 0.2}


def test_unplugged_board_is_named_in_the_configure_error(ros_graph, ros_node, tmp_path):
    port = tmp_path / 'wmm_base'
    os.symlink('/dev/ttyACM_wmm_unplugged', port)
    diag = Diag(ros_node, topics.BASE_DRIVER)
    proc = ros_graph.start('wmm_drivers', 'base_driver', name=topics.BASE_DRIVER,
                           params={'port': str(port), 'autostart': True, **FAST})
    st = diag.wait(lambda s: s.level == DiagnosticStatus.ERROR, 'base ERROR', ros_graph)
    assert st.message == (f'configure failed: cannot open serial port {port} at 115200 baud: no such file or directory; {port} '
                          f'points to /dev/ttyACM_wmm_unplugged, which is gone: the board was unplugged or lost '
                          f'power; check its USB cable and power.')
    wait_until(lambda: 'which is gone: the board was unplugged' in proc.log(), 10, ros_node.spin, 'log line',
               on_timeout=ros_graph.report)
    ros_graph.assert_alive()
