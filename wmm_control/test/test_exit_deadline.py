"""exit_deadline: a process stuck in C with the GIL held (as rclpy's destroy_node is when Fast DDS
livelocks) still ends with the exit status it had decided, its Python stacks on stderr."""
import subprocess
import sys
import textwrap

import pytest

from wmm_control.exit_deadline import end_process_after

STUCK = textwrap.dedent('''
    import ctypes, sys
    from wmm_control.exit_deadline import end_process_after
    for status, after_s in zip(map(int, sys.argv[1::2]), map(float, sys.argv[2::2])):
        end_process_after(status, after_s)
    print('result printed before the teardown', flush=True)
    def stuck_in_c_holding_the_gil():
        ctypes.PyDLL(None).sleep(120)       # libc sleep, GIL held: no Python thread or handler can run
    stuck_in_c_holding_the_gil()
''')


def _run(*args, code=STUCK):
    # the child would sleep 120 s without the deadline; 60 s here is the test's own guard
    return subprocess.run([sys.executable, '-c', code, *map(str, args)], capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize('status', [0, 2, 7])
def test_a_process_stuck_in_c_ends_with_its_status_and_says_where(status):
    res = _run(status, 1.5)
    assert res.returncode == status, res.stderr
    assert res.stdout == 'result printed before the teardown\n'
    assert 'Timeout (' in res.stderr and 'in stuck_in_c_holding_the_gil' in res.stderr, res.stderr


def test_a_later_deadline_replaces_the_earlier_one():
    assert _run(5, 1.5, 3, 2.5).returncode == 3


def test_a_process_that_ends_in_time_keeps_its_own_status():
    res = _run(code='from wmm_control.exit_deadline import end_process_after\n'
                    'end_process_after(5, 30.0)\nraise SystemExit(4)')
    assert res.returncode == 4 and res.stderr == '', res.stderr


@pytest.mark.parametrize('status,after_s', [(-1, 5.0), (256, 5.0), (0, 0.5)])
def test_bad_arguments_are_refused(status, after_s):
    with pytest.raises(ValueError):
        end_process_after(status, after_s)


def test_outside_an_executable_no_deadline_is_armed():
    from wmm_control.exit_deadline import teardown_deadline
    assert teardown_deadline(0) is False          # this test process is not an executable's


# the executables arm their deadline with the status they decided, at their teardown
from wmm_test_support.process_checks import run_with_deadline_seen as _wired  # noqa: E402


def test_estop_reset_arms_its_deadline_with_its_exit_status():
    code, err, out = _wired('wmm_control.nodes.estop_reset', 'estop_reset', '--timeout', '0.3', 'no_such_node')
    assert code == 1 and err.count('armed 1') == 1, out      # no controller answered: FAILED, exit 1


def test_a_refused_start_arms_the_deadline_before_it_destroys_the_half_built_node():
    code, err, out = _wired('wmm_control.nodes.manipulator_controller', 'manipulator_controller',
                            '--ros-args', '-p', 'profile:=lab')
    assert code == 2, out
    # build_node's destroy (first), then the one clear line, then run()'s own teardown
    refusal = next(i for i, ln in enumerate(err) if ln.startswith('manipulator_controller: '))
    assert err[:refusal] == ['armed 2'] and err[refusal + 1:] == ['armed 2'], out


def test_a_cancelled_deadline_lets_the_process_go_on():
    res = _run(code='import time\nfrom wmm_control.exit_deadline import cancel, end_process_after\n'
                    'end_process_after(5, 1.5)\ncancel()\ntime.sleep(3.0)\nprint("went on", flush=True)')
    assert res.returncode == 0 and res.stdout == 'went on\n' and res.stderr == '', res.stderr
