"""Bags written by someone else: an MCAP from an independent writer (mcap_ros2, zstd chunks, no
channel QoS metadata) with the metadata.yaml ``ros2 bag record`` writes on Jazzy (v9) and on Humble
(v5, QoS as a string with integer policies). Our reader, player plan and plot_bag must take them."""
from __future__ import annotations

import itertools
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import bag_synth  # noqa: E402

from wmm_control import topics as T  # noqa: E402
from wmm_sim.bag import BagReader, full_message_definition, metadata, parse_qos_profiles  # noqa: E402
from wmm_sim.nodes.player import plan  # noqa: E402

# as `ros2 bag record -s mcap` (Jazzy) writes it: discovered offers have history unknown, depth 0
JAZZY_META = """rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: {dur}
  starting_time:
    nanoseconds_since_epoch: {start}
  message_count: {n}
  topics_with_message_count:
    - topic_metadata:
        name: /wmm/tracking_error
        type: wmm_msgs/msg/TrackingError
        serialization_format: cdr
        offered_qos_profiles:
          - history: unknown
            depth: 0
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_5a2d4f6eec216ceab1be02d68ecaeb024b23aec505f03f2b40d49e0c7062f3d1
      message_count: {n}
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - rosbag2_2026_12_14-10_00_00_0.mcap
  files:
    - path: rosbag2_2026_12_14-10_00_00_0.mcap
      starting_time:
        nanoseconds_since_epoch: {start}
      duration:
        nanoseconds: {dur}
      message_count: {n}
  custom_data: ~
  ros_distro: jazzy
"""
HUMBLE_META = """rosbag2_bagfile_information:
  version: 5
  storage_identifier: mcap
  duration:
    nanoseconds: {dur}
  starting_time:
    nanoseconds_since_epoch: {start}
  message_count: {n}
  topics_with_message_count:
    - topic_metadata:
        name: /wmm/tracking_error
        type: wmm_msgs/msg/TrackingError
        serialization_format: cdr
        offered_qos_profiles: "- history: 3\\n  depth: 0\\n  reliability: 2\\n  durability: 2\\n  deadline:\\n    sec: 9223372036\\n    nsec: 854775807\\n  lifespan:\\n    sec: 9223372036\\n    nsec: 854775807\\n  liveliness: 1\\n  liveliness_lease_duration:\\n    sec: 9223372036\\n    nsec: 854775807\\n  avoid_ros_namespace_conventions: false"
      message_count: {n}
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - rosbag2_2026_12_14-10_00_00_0.mcap
  files:
    - path: rosbag2_2026_12_14-10_00_00_0.mcap
      starting_time:
        nanoseconds_since_epoch: {start}
      duration:
        nanoseconds: {dur}
      message_count: {n}
"""
N = 25
START = 1_765_700_000_000_000_000


def foreign_bag(path: Path, meta_template: str) -> Path:
    from mcap_ros2.writer import Writer
    path.mkdir()
    with open(path / 'rosbag2_2026_12_14-10_00_00_0.mcap', 'wb') as f:
        w = Writer(f)  # zstd chunks by default
        schema = w.register_msgdef('wmm_msgs/msg/TrackingError', full_message_definition('wmm_msgs/msg/TrackingError'))
        for k in range(N):
            ns = START + k * bag_synth.STEP_NS
            w.write_message(T.TRACKING_ERROR, schema, {
                'header': {'stamp': {'sec': ns // 10**9, 'nanosec': ns % 10**9}, 'frame_id': 'torch'},
                'e1': 1e-3 * k, 'e2': 2e-3, 'e3': -0.1, 'valid': True}, log_time=ns)
        w.finish()
    (path / 'metadata.yaml').write_text(meta_template.format(
        dur=(N - 1) * bag_synth.STEP_NS, start=START, n=N))
    return path


@pytest.mark.parametrize('template,reliability', [(JAZZY_META, 'reliable'), (HUMBLE_META, 'best_effort')])
def test_foreign_bag_reads_decodes_and_plans(tmp_path, template, reliability):
    bag = foreign_bag(tmp_path / 'rosbag2_2026_12_14-10_00_00', template)
    reader = BagReader(bag)
    assert reader.damage is None
    info = reader.topics[T.TRACKING_ERROR]
    assert info.type == 'wmm_msgs/msg/TrackingError' and info.message_count == N
    assert info.offered_qos_profiles[0]['reliability'] == reliability  # from metadata.yaml
    assert reader.metadata.version in (5, 9)
    values = [obj.e1 for _, obj in reader.decoded()]
    assert values == pytest.approx([1e-3 * k for k in range(N)])
    p = plan(reader, start_s=0.1)
    assert p.counts == {T.TRACKING_ERROR: N - 10} and not p.clock_from_bag


def test_foreign_bag_plots_what_it_has(tmp_path, capsys):
    from wmm_sim.plot_bag import main
    bag = foreign_bag(tmp_path / 'jazzy', JAZZY_META)
    assert main([str(bag), '--out', str(tmp_path / 'figs')]) == 0
    assert {p.stem for p in (tmp_path / 'figs').glob('*.png')} == {'fig11_errors_e1_e3', 'fig17_errors_e1_e3_run'}


def test_our_metadata_round_trips_and_matches_the_jazzy_layout(tmp_path):
    bag = foreign_bag(tmp_path / 'jazzy', JAZZY_META)
    meta = metadata.load(bag / 'metadata.yaml')
    rendered = metadata.render(meta)
    assert rendered == (bag / 'metadata.yaml').read_text()  # byte-identical to ros2 bag record's layout


def test_parse_qos_accepts_every_version():
    v9 = [{'history': 'keep_last', 'depth': 10, 'reliability': 'reliable', 'durability': 'transient_local'}]
    assert parse_qos_profiles(v9) == v9
    assert parse_qos_profiles('- history: 1\n  depth: 5\n  reliability: 1\n  durability: 1')[0] == {
        'history': 'keep_last', 'depth': 5, 'reliability': 'reliable', 'durability': 'transient_local'}
    assert parse_qos_profiles('') == [] and parse_qos_profiles(None) == [] and parse_qos_profiles('[') == []


# ---------------------------------------------------------------- older definitions (bag.upgrade)
SAMPLE = Path(__file__).resolve().parents[2] / 'bags' / 'sample'


def test_wheel_encoders_recorded_before_the_valid_field_play_and_replay_as_valid(rclpy_session):
    """bags/sample was recorded before WheelEncoders had ``valid``: its raw CDR does not deserialize
    with the installed type (Fast CDR runs off the end); the player and the replay append valid=true
    (those readings were valid: a faulted board's samples were not published then)."""
    from rclpy.serialization import deserialize_message
    from wmm_msgs.msg import WheelEncoders
    from wmm_sim.bag import upgraders
    from wmm_sim.replay_check import load_replay_input
    reader = BagReader(SAMPLE)
    ups = upgraders(reader)
    assert set(ups) == {T.WHEEL_ENCODERS}
    raw = next(iter(reader.messages([T.WHEEL_ENCODERS]))).data
    with pytest.raises(Exception):
        deserialize_message(raw, WheelEncoders)
    old = reader.decoder(T.WHEEL_ENCODERS)(raw)
    new = deserialize_message(ups[T.WHEEL_ENCODERS](raw), WheelEncoders)
    assert new.valid is True
    assert (new.sequence, new.right_ticks, new.left_ticks, new.ticks_per_rev, new.right_speed) == (
        old.sequence, old.right_ticks, old.left_ticks, old.ticks_per_rev, old.right_speed)
    items = plan(reader, topics=[T.WHEEL_ENCODERS]).iter_items()
    played = list(itertools.islice((d for _, topic, d in items if topic == T.WHEEL_ENCODERS), 20))
    assert len(played) == 20 and all(deserialize_message(d, WheelEncoders).valid for d in played)
    inp = load_replay_input(reader, max_steps=5)
    enc = [d for t in inp.steps for topic, d in inp.sensors[t] if topic == T.WHEEL_ENCODERS]
    assert len(enc) == 5 and all(deserialize_message(d, WheelEncoders).valid for d in enc)


def test_a_bag_of_the_installed_definitions_is_not_upgraded(tmp_path):
    from wmm_sim.bag import upgrader, upgraders
    bag = bag_synth.write_synthetic_bag(tmp_path / 'synth', 5, [T.WHEEL_ENCODERS, T.TRACKING_ERROR])
    assert upgraders(BagReader(bag)) == {}
    # 'valid' in a dependency's comments (std_msgs/Header) is not the field
    old = full_message_definition('wmm_msgs/msg/WheelEncoders').replace('\nbool valid', '\n# (no field)')
    assert upgrader('wmm_msgs/msg/WheelEncoders', old) is not None
    assert upgrader('wmm_msgs/msg/WheelEncoders', full_message_definition('wmm_msgs/msg/WheelEncoders')) is None
    assert upgrader('wmm_msgs/msg/WheelEncoders', '') is None            # no schema: nothing known
    assert upgrader('wmm_msgs/msg/TrackingError', old) is None
