"""Recorder process on a synthetic graph, read back with rosbags (an independent rosbag2 reader)."""
from __future__ import annotations

import signal
import sys
from pathlib import Path

import pytest

from wmm_control import topics as T
from wmm_test_support.graph_probe import wait_until

sys.path.insert(0, str(Path(__file__).parent))
import bag_synth  # noqa: E402

pytestmark = pytest.mark.graph
REPO = Path(__file__).resolve().parents[2]
SYNTH_SCRIPT = str(Path(__file__).parent / 'bag_synth.py')


def committed_typestore():
    """rosbags Jazzy typestore plus the wmm_msgs definitions committed in the repository."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    extra = {}
    for f in sorted((REPO / 'wmm_msgs' / 'msg').glob('*.msg')):
        extra.update(get_types_from_msg(f.read_text(), f'wmm_msgs/msg/{f.stem}'))
    store.register(extra)
    return store


def recorder_counts(diag_bucket, node_name=T.RECORDER):
    """Latest per-topic counts reported by the recorder on /diagnostics."""
    for arr in reversed(diag_bucket):
        for st in arr.status:
            if st.name == node_name:
                return {kv.key: int(kv.value) for kv in st.values if kv.value.isdigit()}
    return {}


def start_recorder(ros_graph, ros_node, bag: Path, topics, **params):
    from diagnostic_msgs.msg import DiagnosticArray
    diag = ros_node.collect(T.DIAGNOSTICS, DiagnosticArray)
    proc = ros_graph.start('wmm_sim', 'recorder', name=T.RECORDER,
                           params={'output': str(bag), 'topics': list(topics), 'report_period_s': 0.2, **params})
    ros_node.wait_for_nodes([T.RECORDER], graph=ros_graph)
    return proc, diag


def start_synth(ros_graph, *args):
    return ros_graph.start_command([sys.executable, SYNTH_SCRIPT, 'publish', *map(str, args)], 'synth')


def test_record_synthetic_graph_read_back_with_rosbags(ros_graph, ros_node, tmp_path):
    from rosbags.rosbag2 import Reader
    from wmm_sim.bag import type_hash
    bag = tmp_path / 'bag_rec'
    topics = list(bag_synth.SYNTH) + [bag_synth.LATE[0]]
    n = 120
    rec, diag = start_recorder(ros_graph, ros_node, bag, topics, flush_period_s=0.3,
                               capture_parameters_of=['wmm_bag_synth'], custom_data=['run=unit test'])
    synth = start_synth(ros_graph, '--count', n, '--rate', 400, '--late-topic')
    wait_until(lambda: 'synth done' in synth.log(), 60, ros_node.spin, 'synthetic publisher',
               on_timeout=ros_graph.report)
    expected = {t: n for t in topics}
    wait_until(lambda: recorder_counts(diag) == expected, 30, ros_node.spin,
               f'recorder to report {expected}', on_timeout=lambda: f'{recorder_counts(diag)}\n{ros_graph.report()}')
    # the parameter capture is asynchronous (service calls once the node is discovered): wait for it
    # before stopping, as for the counts (stopped earlier, a fresh clone's bag had no parameters)
    wait_until(lambda: 'stored the' in rec.log() and 'parameters of wmm_bag_synth' in rec.log(), 30,
               ros_node.spin, "the recorder storing wmm_bag_synth's parameters", on_timeout=ros_graph.report)
    assert rec.stop() == 0, rec.log()
    assert all(f'{t}: {n}' in rec.log() for t in topics), rec.log()

    info = __import__('yaml').safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap' and info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['bag_rec_0.mcap'] and (bag / 'bag_rec_0.mcap').is_file()
    assert info['message_count'] == n * len(topics)
    assert info['duration']['nanoseconds'] > 0 and info['starting_time']['nanoseconds_since_epoch'] > 0
    # custom_data: the parameter's pairs and the captured parameters of the publisher node
    assert info['custom_data']['run'] == 'unit test'
    assert __import__('yaml').safe_load(info['custom_data']['wmm.parameters.wmm_bag_synth'])['use_sim_time'] is False
    by_name = {e['topic_metadata']['name']: e for e in info['topics_with_message_count']}
    assert set(by_name) == set(topics)
    for name, e in by_name.items():
        tm = e['topic_metadata']
        assert e['message_count'] == n
        assert tm['type'] == (bag_synth.SYNTH.get(name) or bag_synth.LATE[1])
        assert tm['type_description_hash'] == type_hash(tm['type'])
        assert tm['serialization_format'] == 'cdr'
        assert tm['offered_qos_profiles'] and tm['offered_qos_profiles'][0]['reliability'] == 'reliable'

    store = committed_typestore()
    seen = {t: [] for t in topics}
    with Reader(bag) as reader:
        assert {c.topic for c in reader.connections} == set(topics)
        for conn in reader.connections:
            if conn.msgtype.startswith('wmm_msgs/'):  # the full text starts with the committed .msg
                committed = (REPO / 'wmm_msgs' / 'msg' / (conn.msgtype.split('/')[-1] + '.msg')).read_text()
                assert conn.msgdef.data.startswith(committed)
                assert '\nMSG: std_msgs/Header\n' in conn.msgdef.data
            assert conn.digest == type_hash(conn.msgtype)
        for conn, _t, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            seen[conn.topic].append(bag_synth.index_of(conn.topic, msg))
            if conn.topic == T.TRACKING_ERROR:
                k = seen[conn.topic][-1]
                assert msg.e1 == pytest.approx(1e-3 * k) and msg.valid
    for t in topics:
        assert seen[t] == list(range(n)), t


def test_sigkill_leaves_bag_readable_up_to_last_chunk(ros_graph, ros_node, tmp_path):
    from rosbags.rosbag2 import Reader
    from wmm_sim.bag import BagReader, repair
    bag = tmp_path / 'bag_kill'
    topics = [T.TRACKING_ERROR, T.JOINT_STATES]
    rec, diag = start_recorder(ros_graph, ros_node, bag, topics, flush_period_s=0.1)
    start_synth(ros_graph, '--count', 100000, '--rate', 100, '--topics', *topics)
    wait_until(lambda: min(recorder_counts(diag).get(t, 0) for t in topics) >= 60, 60, ros_node.spin,
               'recorder to receive 60 messages per topic', on_timeout=ros_graph.report)
    rec.signal(signal.SIGKILL)
    rec.popen.wait(10)
    assert rec.popen.returncode == -signal.SIGKILL

    reader = BagReader(bag)
    # no summary/footer (never closed), possibly a partly written last record: named, not fatal
    assert reader.damage and ('footer' in reader.damage or 'truncated' in reader.damage), reader.damage
    store = committed_typestore()
    ks = {t: [] for t in topics}
    for m, obj in reader.decoded():
        ks[m.topic].append(bag_synth.index_of(m.topic, obj))
        store.deserialize_cdr(m.data, reader.topics[m.topic].type)
    for t in topics:
        assert len(ks[t]) >= 40 and ks[t] == list(range(len(ks[t]))), t  # a gap-free prefix
    # repaired (summary + exact metadata), the independent reader reads the same healthy prefix
    meta = repair(bag, tmp_path / 'bag_fixed')
    assert meta.message_count == sum(len(v) for v in ks.values())
    with Reader(tmp_path / 'bag_fixed') as rb:
        got = {t: [bag_synth.index_of(c.topic, store.deserialize_cdr(raw, c.msgtype))
                   for c, _t, raw in rb.messages() if c.topic == t] for t in topics}
    assert got == ks
