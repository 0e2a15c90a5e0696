"""The board_emulators node as a process: boards on pty symlinks, a driver on top, faults by parameter."""
import importlib
import math
import os
import sys

import pytest

_mod = sys.modules.get('wmm_sim')
if _mod is not None and getattr(_mod, '__file__', None) is None:
    del sys.modules['wmm_sim']
importlib.import_module('wmm_sim')

from wmm_control import topics  # noqa: E402
from wmm_test_support.graph_probe import call_idempotent, wait_until  # noqa: E402

pytestmark = pytest.mark.graph


def _set(probe, graph, name, value, node='board_emulators'):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    client = probe.node.create_client(SetParameters, f'/{node}/set_parameters')
    if isinstance(value, str):
        pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    else:
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
    req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
    return call_idempotent(client, req, 20, probe.spin, client.srv_name, graph.report).results[0]


def test_node_serves_boards_and_injects_faults(ros_graph, ros_node, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray
    from wmm_msgs.msg import TrackingError
    paths = {k: str(tmp_path / k) for k in ('touch', 'arm_joints', 'arm_motors', 'base')}
    ros_graph.start('wmm_sim', 'board_emulators', name='board_emulators',
                    params={f'{k}_path': v for k, v in paths.items()} | {'touch_e3': 0.1})
    wait_until(lambda: all(os.path.islink(p) for p in paths.values()), 20, ros_node.spin, 'pty symlinks',
               on_timeout=ros_graph.report)
    errs = ros_node.collect(topics.TRACKING_ERROR, TrackingError)
    diags = ros_node.collect(topics.DIAGNOSTICS, DiagnosticArray)
    ros_graph.start('wmm_drivers', 'touch_sensor_driver', name=topics.TOUCH_SENSOR_DRIVER,
                    params={'port': paths['touch'], 'autostart': True, 'diagnostics_period_s': 0.2})
    ros_node.wait_for_messages(topics.TRACKING_ERROR, 3, graph=ros_graph)
    assert errs[-1].valid and errs[-1].e3 == pytest.approx(0.1, abs=1e-3)

    assert _set(ros_node, ros_graph, 'touch_e3', -0.2).successful
    wait_until(lambda: errs[-1].e3 == pytest.approx(-0.2, abs=1e-3), 10, ros_node.spin, 'new e3')

    refused = _set(ros_node, ros_graph, 'inject', 'touch:meteor')
    assert not refused.successful and 'unknown fault' in refused.reason
    assert _set(ros_node, ros_graph, 'inject', 'touch:bad_crc:5').successful

    def crc_rejections():
        for arr in reversed(diags):
            for st in arr.status:
                if st.name.startswith(topics.TOUCH_SENSOR_DRIVER):
                    return int({kv.key: kv.value for kv in st.values}.get('rejected_crc', 0))
        return 0
    wait_until(lambda: crc_rejections() >= 5, 20, ros_node.spin, 'CRC errors in the driver diagnostics',
               on_timeout=ros_graph.report)
    assert all(m.valid and math.isfinite(m.e3) for m in errs)
    ros_graph.assert_alive()


def test_node_hosts_only_the_weld_board_for_the_weld_driver_and_injects_its_faults(ros_graph, ros_node, tmp_path,
                                                                                   request):
    """What make sim --hil runs (wmm_sim.graph): board_emulators with boards=[weld] and the real
    weld_driver on its pty; the power-source faults by parameter, seen on /wmm/weld/state."""
    from wmm_msgs.msg import WeldState
    path = str(tmp_path / 'weld')
    ros_graph.start('wmm_sim', 'board_emulators', name='board_emulators',
                    params={'boards': ['weld'], 'weld_path': path, 'touch_path': str(tmp_path / 'touch'),
                            'weld_ignition_delay_s': 0.05})
    wait_until(lambda: os.path.islink(path), 20, ros_node.spin, 'weld pty symlink', on_timeout=ros_graph.report)
    assert not os.path.exists(str(tmp_path / 'touch'))          # not in boards: not emulated
    from wmm_test_support.weld_standin import SupervisorStandIn
    states = ros_node.collect(topics.WELD_STATE, WeldState)
    ros_graph.start('wmm_drivers', 'weld_driver', name=topics.WELD_DRIVER,
                    params={'port': path, 'autostart': True, 'diagnostics_period_s': 0.2,
                            'stream_timeout_s': 0.3})     # a test process's scheduling, not the robot's 2 periods
    ros_node.wait_for_messages(topics.WELD_STATE, 3, graph=ros_graph)
    sup = SupervisorStandIn(ros_node)        # the weld driver takes commands from its supervisor only
    request.addfinalizer(sup.close)

    def stream(gas, arc, pred, what):
        sup.want(gas, arc)
        wait_until(pred, 15, ros_node.spin, what, on_timeout=ros_graph.report)

    refused = _set(ros_node, ros_graph, 'inject', 'touch:no_ignition')
    assert not refused.successful                                 # a weld fault, not a touch one
    assert _set(ros_node, ros_graph, 'inject', 'weld:no_ignition').successful
    stream(True, False, lambda: states[-1].gas_on, 'gas on')
    stream(True, True, lambda: sum(1 for m in states if m.arc_on) > 30, 'contactor closed for 30 samples')
    assert not any(m.arc_established for m in states)             # the strike failed
    stream(True, False, lambda: not states[-1].arc_on, 'contactor open')
    stream(True, True, lambda: states[-1].arc_established, 'the next strike ignites')
    assert states[-1].current > 100.0
    assert _set(ros_node, ros_graph, 'inject', 'weld:arc_drop').successful
    stream(True, True, lambda: states[-1].board_fault and not states[-1].arc_established, 'arc lost, board fault')
    assert _set(ros_node, ros_graph, 'inject', 'weld:vanish:1.0').successful
    stream(True, True, lambda: 'port lost' in states[-1].reason, 'reconnected, held off until re-armed')
    ros_graph.assert_alive()
