"""The process runner: a child that outlives its deadline says where it hung (its stacks in its log)."""
import shutil
import signal
import sys
import textwrap

import pytest

from wmm_sim.process_graph import RosGraph

# a child that ignores SIGINT and blocks in a named function, as a node stuck in start-up would
HANG = textwrap.dedent('''
    import signal, sys, time
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    def stuck_in_start_up():
        print('started', flush=True)
        while True:
            time.sleep(0.05)
    stuck_in_start_up()
''')


def _started(proc):
    import time
    deadline = time.monotonic() + 20.0
    while 'started' not in proc.log():
        assert time.monotonic() < deadline and proc.alive(), proc.log()
        time.sleep(0.02)


def _wait_on_a_hung_child(tmp_path, label):
    """The hung child (ended) and the message of the TimeoutError of its wait(0.5)."""
    with RosGraph(tmp_path) as graph:
        proc = graph.start_command([sys.executable, '-c', HANG], label)
        _started(proc)
        with pytest.raises(TimeoutError) as exc:
            proc.wait(0.5)
    return proc, str(exc.value)


def test_wait_past_its_deadline_writes_the_stacks_kills_and_names_the_process(tmp_path):
    proc, msg = _wait_on_a_hung_child(tmp_path, 'hanger')
    assert not proc.alive() and proc.popen.returncode == -signal.SIGABRT
    assert msg.startswith('hanger (pid ') and 'still running after 0.5 s' in msg
    assert 'Fatal Python error: Aborted' in msg and 'in stuck_in_start_up' in msg, msg


def test_wait_returns_the_exit_code_of_a_process_that_ends(tmp_path):
    with RosGraph(tmp_path) as graph:
        proc = graph.start_command([sys.executable, '-c', 'raise SystemExit(3)'], 'quick')
        assert proc.wait(30.0) == 3


def test_stop_of_a_process_that_ignores_sigint_writes_its_stacks_then_ends_it(tmp_path):
    with RosGraph(tmp_path) as graph:
        proc = graph.start_command([sys.executable, '-c', HANG], 'deaf')
        _started(proc)
        assert proc.stop(timeout=0.5) == -signal.SIGABRT
        assert 'in stuck_in_start_up' in proc.log(), proc.log()


def test_a_sigint_is_still_enough_for_a_process_that_handles_it(tmp_path):
    with RosGraph(tmp_path) as graph:
        proc = graph.start_command([sys.executable, '-c', 'import time\nprint("started", flush=True)\n'
                                    'time.sleep(60)'], 'polite')
        _started(proc)
        assert proc.stop(timeout=5.0) not in (None, -signal.SIGABRT, -signal.SIGKILL)
        assert 'Fatal Python error' not in proc.log()


@pytest.mark.skipif(shutil.which('gdb') is None, reason='gdb is not installed: only the Python stacks are written')
def test_a_hung_process_also_gets_its_native_stacks_in_its_log(tmp_path):
    _, msg = _wait_on_a_hung_child(tmp_path, 'native')
    # the C frames of the sleep the Python frame is blocked in, before faulthandler's Python stacks
    assert 'native stacks of pid' in msg and 'Thread 1' in msg and 'in stuck_in_start_up' in msg, msg
    assert msg.index('native stacks of pid') < msg.index('Fatal Python error: Aborted'), msg


def test_wait_exit_spins_until_the_exit_and_ends_a_hung_process_with_its_stacks(tmp_path):
    from wmm_test_support.graph_probe import wait_exit
    spun = []
    with RosGraph(tmp_path) as graph:
        quick = graph.start_command([sys.executable, '-c', 'import time; time.sleep(0.3); raise SystemExit(4)'], 'q')
        assert wait_exit(quick, 30.0, spun.append) == 4 and spun
        proc = graph.start_command([sys.executable, '-c', HANG], 'stuck')
        _started(proc)
        with pytest.raises(TimeoutError) as exc:
            wait_exit(proc, 0.3, what='the stuck one to exit')
        assert not proc.alive() and proc.aborted
        msg = str(exc.value)
        assert msg.startswith('waiting for the stuck one to exit: stuck (pid ') and 'after 0.3 s' in msg, msg
        assert 'in stuck_in_start_up' in msg and 'in stuck_in_start_up' in graph.report(tail_lines=1), msg
