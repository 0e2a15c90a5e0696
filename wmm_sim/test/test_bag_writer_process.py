"""BagWriterProcess (the composed recorder's writer in a child process) writes the file BagWriter writes,
byte for byte; a parent killed with SIGKILL leaves a closed, complete bag of what it had piped; a failed
write is raised by a later call; Ctrl-C to the process group does not stop the child before the bag is
closed."""
import os
import random
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from wmm_sim.bag import BagReader, BagWriteError, BagWriter, default_qos_dict
from wmm_sim.bag import metadata as md
from wmm_sim.bag.writer_process import PIPE_BATCH, BagWriterProcess

TOPICS = {'/wmm/tracking_error': 'wmm_msgs/msg/TrackingError', '/wmm/joint_states': 'sensor_msgs/msg/JointState',
          '/clock': 'rosgraph_msgs/msg/Clock'}


def _messages(seed, n=600):
    rng = random.Random(seed)
    names, out, t = list(TOPICS), [], 1_700_000_000_000_000_000
    for _ in range(n):
        t += rng.randint(-2_000_000, 10_000_000)          # log times out of order now and then
        out.append((rng.choice(names), t, t - rng.randint(0, 1000),
                    bytes(rng.randrange(256) for _ in range(rng.randint(4, 900)))))
    return out


def _write(cls, path, chunk_size, messages):
    with cls(path, chunk_size=chunk_size, custom_data={'wmm.run': 'x'}) as w:
        for topic, ty in TOPICS.items():
            w.add_topic(topic, ty, [default_qos_dict()])
        writers = {topic: w.writer_for(topic) for topic in TOPICS}
        for i, (topic, t, pt, data) in enumerate(messages):
            if i % 2:
                writers[topic](t, data, pt)
            else:
                w.write(topic, t, data, publish_time_ns=pt)
            if i % 97 == 96:
                w.flush()
            if i == 300:
                w.set_custom_data('wmm.parameters.x', 'a: 1\n')
    return (path / f'{path.name}_0.mcap').read_bytes(), (path / 'metadata.yaml').read_text()


@pytest.mark.parametrize('chunk_size', [512, 786432])
def test_the_child_writes_the_file_the_in_process_writer_writes(tmp_path, chunk_size):
    messages = _messages(chunk_size)
    assert sum(len(m[3]) for m in messages) > 4 * PIPE_BATCH      # several batches between the flushes
    child = _write(BagWriterProcess, tmp_path / 'child', chunk_size, messages)
    here = _write(BagWriter, tmp_path / 'here', chunk_size, messages)
    assert child[0] == here[0]
    assert child[1] == here[1].replace('here_0', 'child_0')
    got = [(m.topic, m.log_time_ns, m.data) for m in BagReader(tmp_path / 'child').messages()]
    assert sorted(got) == sorted((tp, t, d) for tp, t, _, d in messages)


def test_an_existing_bag_directory_is_refused_at_construction(tmp_path):
    (tmp_path / 'bag').mkdir()
    (tmp_path / 'bag' / 'x').write_text('')
    with pytest.raises(BagWriteError, match='already exists'):
        BagWriterProcess(tmp_path / 'bag')


def _running(pid: int) -> bool:
    """``pid`` exists and is not a zombie (orphaned, it is reaped by whoever adopted it)."""
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except FileNotFoundError:
        return False


def test_a_parent_killed_with_sigkill_leaves_a_closed_bag_of_what_it_piped(tmp_path):
    bag = tmp_path / 'bag'
    code = textwrap.dedent(f'''
        import os, signal, sys
        from wmm_sim.bag import default_qos_dict
        from wmm_sim.bag.writer_process import BagWriterProcess
        w = BagWriterProcess({str(bag)!r})
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [default_qos_dict()])
        write = w.writer_for('/clock')
        for k in range(500):
            write(1000 + k, bytes(8), 1000 + k)
        w.flush()                          # piped: the child has all 500
        print(w._proc.pid, flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    ''')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=60)
    assert r.returncode == -signal.SIGKILL, r.stderr
    child = int(r.stdout.split()[0])
    deadline = time.monotonic() + 30.0
    while _running(child):
        assert time.monotonic() < deadline, 'the writer process did not end after its parent died'
        time.sleep(0.05)
    meta = md.load(bag / 'metadata.yaml')
    assert meta.message_count == 500
    reader = BagReader(bag)
    assert [m.log_time_ns for m in reader.messages()] == [1000 + k for k in range(500)]
    assert (bag / 'bag_0.mcap').read_bytes()[-8:] == b'\x89MCAP0\r\n'       # the footer: closed


def test_a_failed_write_in_the_child_is_raised_by_a_later_call(tmp_path):
    w = BagWriterProcess(tmp_path / 'bag')
    w.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [default_qos_dict()])
    write = w.writer_for('/clock')
    write(1, bytes(8), 1)
    shutil.rmtree(tmp_path / 'bag')           # the flush's metadata.yaml rewrite fails in the child
    deadline = time.monotonic() + 30.0
    with pytest.raises(BagWriteError, match='failed'):
        while True:
            w.flush()
            write(2, bytes(8), 2)
            assert time.monotonic() < deadline, 'the failure never came back'
            time.sleep(0.01)
    with pytest.raises(BagWriteError):
        w.flush()                              # stays failed
    with pytest.raises(BagWriteError):
        w.close()
    assert w._proc.poll() is not None          # and the child is gone


def test_ctrl_c_to_the_child_does_not_stop_it_before_the_bag_is_closed(tmp_path):
    w = BagWriterProcess(tmp_path / 'bag')
    w.add_topic('/clock', 'rosgraph_msgs/msg/Clock', [default_qos_dict()])
    for sig in (signal.SIGINT, signal.SIGTERM):
        w._proc.send_signal(sig)
    w.write('/clock', 5, bytes(8))
    w.flush()
    assert w._proc.poll() is None
    w.close()
    assert w._proc.returncode == 0
    assert md.load(tmp_path / 'bag' / 'metadata.yaml').message_count == 1
    with pytest.raises(BagWriteError, match='closed'):
        w.write('/clock', 6, bytes(8))


def test_a_tool_that_reads_the_frames_locals_does_not_break_the_pipe(tmp_path):
    """A profiler (pyinstrument), a debugger or a traceback with locals reads ``frame.f_locals``: in
    CPython 3.11 that snapshot keeps the frame's local objects alive after they were rebound. A view of
    the shared frame buffer pinned that way made its ``clear()`` raise BufferError (seen under
    pyinstrument in the composed recorder's first add_topic). Nothing of the buffer may be exported."""
    def read_locals(frame, event, arg):
        # a sampling profiler's snapshot falls anywhere and its next one much later: here, at each call
        # of os.write and at no event after it
        if event == 'c_call' and arg is os.write:
            frame.f_locals      # noqa: B018 - the snapshot is the point

    messages = _messages(7, n=200)
    sys.setprofile(read_locals)
    try:
        child = _write(BagWriterProcess, tmp_path / 'child', 512, messages)
    finally:
        sys.setprofile(None)
    here = _write(BagWriter, tmp_path / 'here', 512, messages)
    assert child[0] == here[0]
