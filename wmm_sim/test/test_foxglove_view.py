"""`make sim ARGS=--view` (issue 16, item 3): a WebSocket client on the host's 127.0.0.1 gets the
advertised channels and messages of a sim running in its own network namespace; the layout in the
repo plots fields that exist, and opens the committed bag."""
import json
import os
import re
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from wmm_control import topics as T
from wmm_sim import attach
from wmm_sim import foxglove_bridge as fb

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = ROOT / 'wmm_sim' / 'foxglove' / 'wmm_layout.json'
SAMPLE_BAG = ROOT / 'bags' / 'sample'


def _layout_paths():
    cfg = json.loads(LAYOUT.read_text())['configById']
    plots = [p['value'] for k, c in cfg.items() if k.startswith('Plot!') for p in c['paths']]
    scene = [t for k, c in cfg.items() if k.startswith('3D!') for t in c['topics']]
    return cfg, plots, scene


def _split(path):
    """'/wmm/tracking_error.e1' -> ('/wmm/tracking_error', ['e1'])."""
    topic, _, fields = path.partition('.')
    return topic, fields.split('.')


def test_layout_has_a_3d_scene_and_plots_of_e1_to_e6_and_the_torch_speed():
    cfg, plots, scene = _layout_paths()
    assert T.SIM_MARKERS in scene
    fields = {(t, f[-1]) for t, f in map(_split, plots)}
    assert {(T.TRACKING_ERROR, 'e1'), (T.TRACKING_ERROR, 'e2'), (T.TRACKING_ERROR, 'e3'),
            (T.PLATFORM_ERROR, 'e4'), (T.PLATFORM_ERROR, 'e5'), (T.PLATFORM_ERROR, 'e6'),
            (fb.TORCH_TOPIC, 'speed_mm_s')} <= fields
    # every panel of the layout tree is configured, and every configured panel is placed
    placed = set(re.findall(r'"((?:3D|Plot)![\w]+)"', json.dumps(json.loads(LAYOUT.read_text())['layout'])))
    assert placed == set(cfg)


def test_every_plotted_field_exists_in_its_message_and_the_committed_bag_has_the_topic():
    from wmm_sim.bag import BagReader
    from wmm_sim.bag.definitions import full_message_definition
    by_name = {t.name: t for t in T.TOPICS}
    in_bag = set(BagReader(SAMPLE_BAG).topics)
    _, plots, scene = _layout_paths()
    for path in plots:
        topic, fields = _split(path)
        if topic == fb.TORCH_TOPIC:                      # derived live (no bag has it): its JSON schema
            assert fields[-1] in fb.TORCH_SCHEMA['properties'], path
            continue
        assert topic in by_name and topic in in_bag, path
        definition = full_message_definition(by_name[topic].type)
        assert re.search(rf'^\w[\w/]*(\[\d*\])? {re.escape(fields[-1])}\b', definition, re.M), path
    assert set(scene) <= in_bag


def _free_port() -> int:
    s = socket.socket()
    s.bind(('127.0.0.1', 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.mark.graph
def test_make_sim_view_serves_channels_and_messages_to_the_host(tmp_path):
    from rclpy.serialization import deserialize_message
    from wmm_msgs.msg import TrackingError
    from wmm_test_support.foxglove_client import ViewClient
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if k not in ('WMM_IN_LOCALNET', 'ROS_DOMAIN_ID')}
    env.update(WMM_SIM_STARTUP_TIMEOUT_S='60', PYTHONUNBUFFERED='1')
    # in real time: a lockstep run ends with its weld, 2 s after the progress line at 33x real time,
    # before the client has subscribed (the same as test_attach's probe); the view is the same
    proc = subprocess.Popen(['bash', str(ROOT / 'scripts' / 'sim.sh'), '--realtime', '--view',
                             '--view-port', str(port), '--out', str(tmp_path), '--no-plots'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    lines, client = [], None
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if 'RTF' in line:
                break
        out = ''.join(lines)
        assert 'RTF' in out, 'run_sim did not start the weld:\n' + out
        assert f'live view: open ws://127.0.0.1:{port}' in out, out
        rec = json.loads(((tmp_path / 'latest').resolve() / attach.RECORD).read_text())
        if subprocess.run(['unshare', '--net', '--', 'true'], capture_output=True).returncode == 0:
            # the sim is in a namespace of its own: what we reach is the host half of the relay
            assert rec['private_netns'] and rec['netns'] != attach.netns_id(), rec
            assert 'socket' in rec['view'], rec
        client = ViewClient(f'ws://127.0.0.1:{port}', open_timeout=30)
        wanted = {t.name for t in T.TOPICS} | {fb.TORCH_TOPIC}
        client.pump_until(lambda: wanted <= set(client.channels), 30, 'every contract topic advertised')
        ch = client.channels[T.TRACKING_ERROR]
        assert (ch['encoding'], ch['schemaEncoding'], ch['schemaName']) == ('cdr', 'ros2msg',
                                                                            'wmm_msgs/msg/TrackingError')
        topics = [T.TRACKING_ERROR, T.PLATFORM_ERROR, T.SIM_MARKERS, fb.TORCH_TOPIC]
        client.subscribe(topics)
        client.pump_until(lambda: all(client.messages.get(t) for t in topics), 60,
                          'a message on each subscribed channel')
        err = deserialize_message(client.messages[T.TRACKING_ERROR][-1][1], TrackingError)
        assert err.header.frame_id == T.TORCH_FRAME
        torch = json.loads(client.messages[fb.TORCH_TOPIC][-1][1])
        assert torch['speed_mm_s'] >= 0.0
    finally:
        if client is not None:
            client.close()
        os.killpg(proc.pid, signal.SIGINT)
        try:
            rest, _ = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            rest, _ = proc.communicate()
    assert 'foxglove_view 0' in rest, rest                 # the view node exited cleanly
