"""The graph fixture's failure report: a failed test's report carries every node process's log,
taken after the processes were stopped (so a hung one's stacks are in it)."""
import os
import subprocess
import sys
import textwrap
from pathlib import Path

TEST_SUPPORT = Path(__file__).resolve().parents[1] / 'test_support'

FAILING = textwrap.dedent('''
    import sys, time

    def test_fails_with_a_process_running(ros_graph):
        proc = ros_graph.start_command([sys.executable, '-c',
                                        'print("the-node-said-this", flush=True)\\nimport time\\ntime.sleep(60)'],
                                       'talker')
        deadline = time.monotonic() + 20
        while 'the-node-said-this' not in proc.log() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert False, 'failing on purpose'
''')


def test_a_failed_graph_test_prints_the_node_logs(tmp_path):
    (tmp_path / 'test_failing.py').write_text(FAILING)
    out = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                          '-p', 'wmm_test_support.pytest_plugin', str(tmp_path / 'test_failing.py')],
                         cwd=tmp_path, capture_output=True, text=True, timeout=120,
                         env={**os.environ, 'PYTHONPATH': os.pathsep.join(
                             [str(TEST_SUPPORT), *filter(None, [os.environ.get('PYTHONPATH')])])}).stdout
    assert '1 failed' in out, out
    assert 'Captured node logs' in out and '----- talker (pid ' in out, out
    # the log after the stop: the process was running when the test failed, not when it was reported
    assert 'the-node-said-this' in out and 'running) -----' not in out, out
