"""The ROS-free part of the live view (wmm_sim.foxglove_bridge): channels, schemas, torch speed."""
import json
import math

import pytest

from wmm_sim import foxglove_bridge as fb
from wmm_test_support.foxglove_client import ViewClient


@pytest.fixture
def server():
    s = fb.ViewServer(port=0)
    yield s
    s.stop()


def test_a_client_gets_the_advertised_ros2msg_channels_and_the_cdr_bytes(server):
    server.add_cdr_topic('/wmm/tracking_error', 'wmm_msgs/msg/TrackingError')
    server.add_json_topic(fb.TORCH_TOPIC, fb.TORCH_SCHEMA)
    assert server.port > 0
    client = ViewClient(f'ws://127.0.0.1:{server.port}')
    try:
        client.pump_until(lambda: {'/wmm/tracking_error', fb.TORCH_TOPIC} <= set(client.channels), 10,
                          'the advertised channels')
        ch = client.channels['/wmm/tracking_error']
        assert (ch['encoding'], ch['schemaName'], ch['schemaEncoding']) == ('cdr', 'wmm_msgs/msg/TrackingError',
                                                                             'ros2msg')
        assert 'float64 e1' in ch['schema'] and 'MSG: std_msgs/Header' in ch['schema']
        client.subscribe(['/wmm/tracking_error', fb.TORCH_TOPIC])

        def send_and_check():
            server.log('/wmm/tracking_error', b'\x00\x01\x00\x00cdr-bytes', log_time_ns=123)
            server.log(fb.TORCH_TOPIC, {'stamp_s': 1.0, 'speed_mm_s': 5.0})
            return len(client.messages.get(fb.TORCH_TOPIC, [])) > 0 and client.messages.get('/wmm/tracking_error')
        client.pump_until(send_and_check, 10, 'a message on each subscribed channel')
        assert client.messages['/wmm/tracking_error'][0] == (123, b'\x00\x01\x00\x00cdr-bytes')
        assert json.loads(client.messages[fb.TORCH_TOPIC][0][1])['speed_mm_s'] == 5.0
    finally:
        client.close()


def test_server_binds_loopback_only(server):
    import subprocess
    out = subprocess.run(['ss', '-ltnH'], capture_output=True, text=True).stdout
    mine = [l for l in out.splitlines() if f':{server.port} ' in l]
    assert mine and all('127.0.0.1:' in l for l in mine), out


def test_bad_port_is_a_clear_error():
    with pytest.raises(ValueError, match='port 70000 is not valid'):
        fb.ViewServer(port=70000)


def test_torch_speed_of_a_straight_platform_with_a_still_arm():
    from wmm_control.params import Geometry
    t = fb.TorchSpeed(Geometry())
    assert t.on_platform(0.0, 0, 0, 0, 0.01, 0.0) is None          # no joints yet
    t.on_joints(0.0, [math.pi / 2, 0.0, 0.0], [0.0, 0.0, 0.0])
    v = t.on_platform(0.1, 0.001, 0, 0, 0.01, 0.0)
    assert v['speed_mm_s'] == pytest.approx(10.0)
    # the arm swinging adds its own velocity: rotating joint 1 at w moves E by L_total * w
    g = Geometry()
    t.on_joints(0.2, [math.pi / 2, 0.0, 0.0], [0.1, 0.0, 0.0])
    v = t.on_platform(0.2, 0.001, 0, 0, 0.0, 0.0)
    assert v['speed_mm_s'] == pytest.approx(1000 * 0.1 * (g.L1 + g.L2 + g.L3))


def test_torch_speed_ignores_malformed_and_nan_input():
    t = fb.TorchSpeed()
    t.on_joints(0.0, [0.1, 0.2], [0.0, 0.0])                          # too short: ignored
    assert t.on_platform(0.0, 0, 0, 0, 0.01, 0.0) is None
    t.on_joints(0.0, [0.1, 0.2, 0.3], [0.0, float('nan'), 0.0])
    assert t.on_platform(0.0, 0, 0, 0, 0.01, 0.0) is None
