"""BagWriter's chunk appender (the composed recorder's fast path) writes the file mcap's own
``Writer.add_message`` writes, byte for byte: same records, chunks, indexes, statistics, summary."""
import random

import pytest

from wmm_sim.bag import BagReader, BagWriter, default_qos_dict

TOPICS = {'/wmm/tracking_error': 'wmm_msgs/msg/TrackingError', '/wmm/joint_states': 'sensor_msgs/msg/JointState',
          '/clock': 'rosgraph_msgs/msg/Clock'}


def _write(path, fast: bool, chunk_size: int, messages, bound: bool = False):
    with BagWriter(path, chunk_size=chunk_size, fast_path=fast) as w:
        assert (w._append is not None) == fast
        for topic, ty in TOPICS.items():
            w.add_topic(topic, ty, [default_qos_dict()])
        writers = {topic: w.writer_for(topic) for topic in TOPICS}     # the composed recorder's
        for i, (topic, t, pt, data) in enumerate(messages):
            if bound:
                writers[topic](t, data, pt)
            else:
                w.write(topic, t, data, publish_time_ns=pt)
            if i % 97 == 96:
                w.flush()           # the recorder's periodic flush ends the open chunk
    return (path / f'{path.name}_0.mcap').read_bytes(), (path / 'metadata.yaml').read_text()


@pytest.mark.parametrize('chunk_size', [512, 4096, 786432])
def test_fast_path_writes_the_same_file(tmp_path, chunk_size):
    rng = random.Random(chunk_size)
    names = list(TOPICS)
    messages = []
    t = 1_700_000_000_000_000_000
    for k in range(600):
        t += rng.randint(-2_000_000, 10_000_000)          # log times out of order now and then
        data = bytes(rng.randrange(256) for _ in range(rng.randint(4, 200)))
        messages.append((rng.choice(names), t, t - rng.randint(0, 1000), data))
    fast = _write(tmp_path / 'fast', True, chunk_size, messages)
    slow = _write(tmp_path / 'slow', False, chunk_size, messages)
    bound = _write(tmp_path / 'bound', True, chunk_size, messages, bound=True)
    assert fast[0] == slow[0] == bound[0]
    # metadata.yaml: the same counts and times (the file names differ with the directory names)
    assert fast[1] == slow[1].replace('slow_0', 'fast_0') == bound[1].replace('bound_0', 'fast_0')
    got = [(m.topic, m.log_time_ns, m.data) for m in BagReader(tmp_path / 'fast').messages()]
    assert sorted(got) == sorted((tp, t, d) for tp, t, _, d in messages)
