"""wmm_control.interrupts: a signal never interrupts an executor turn.

The unit tests call the handler by hand; the process test lands a real SIGTERM exactly where the
fresh-clone failure had it (after rclpy's executor made a callback's Task, before it ran it): raised
there, Python warns at exit that the coroutine was never awaited; deferred, it does not."""
import signal
import subprocess
import sys

import pytest

from wmm_control.interrupts import DeferredInterrupt


def test_outside_a_deferred_block_a_signal_raises_at_once():
    d = DeferredInterrupt()
    with pytest.raises(KeyboardInterrupt):
        d.handler(signal.SIGTERM, None)
    assert d.signalled == [signal.SIGTERM]


def test_inside_a_block_a_signal_is_raised_when_the_outermost_block_ends():
    d = DeferredInterrupt()
    ran = []
    with pytest.raises(KeyboardInterrupt):
        with d.deferred():
            with d.deferred():
                d.handler(signal.SIGINT, None)     # recorded, not raised
                ran.append('inner')
            ran.append('outer')                     # the inner end does not raise either
    assert ran == ['inner', 'outer'] and d.signalled == [signal.SIGINT]
    with d.deferred():                              # consumed: the next block is quiet
        ran.append('next')
    assert ran[-1] == 'next'


def test_an_exception_of_the_block_goes_first_and_the_signal_stays_recorded():
    d = DeferredInterrupt()
    with pytest.raises(RuntimeError, match='context shut down'):
        with d.deferred():
            d.handler(signal.SIGTERM, None)
            raise RuntimeError('context shut down')
    assert d.signalled == [signal.SIGTERM]


SCRIPT = r'''
import os, signal, sys
import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from wmm_control.interrupts import DeferredInterrupt
mode = sys.argv[1]
make = Executor._make_handler
fired = []
def make_then_signal(self, *args):
    task = make(self, *args)
    if not fired:                      # the signal lands right after the Task is made, once
        fired.append(1)
        os.kill(os.getpid(), signal.SIGTERM)
    return task
Executor._make_handler = make_then_signal
d = DeferredInterrupt()
if mode == 'deferred':
    signal.signal(signal.SIGTERM, d.handler)
else:                                  # replay_check before the fix: raise wherever it lands
    def raise_now(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, raise_now)

def run():                             # as replay_check's run_replay: the executor is a local
    node = rclpy.create_node('wmm_interrupt_probe')
    node.create_timer(0.001, lambda: None)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        for _ in range(100):
            if mode == 'deferred':
                with d.deferred():
                    ex.spin_once(timeout_sec=0.5)
            else:
                ex.spin_once(timeout_sec=0.5)
    finally:
        node.destroy_node()

rclpy.init()
try:
    run()
    print('no signal?')
except KeyboardInterrupt:
    pass
rclpy.try_shutdown()
print('interrupted', flush=True)
'''


@pytest.mark.parametrize('mode', ['raise', 'deferred'])
def test_a_sigterm_inside_an_executor_turn(mode):
    p = subprocess.run([sys.executable, '-c', SCRIPT, mode], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout.strip().endswith('interrupted'), p.stdout + p.stderr
    never_awaited = 'was never awaited' in p.stderr
    # 'raise' is the mechanism of the failure (so the probe does land the signal there); 'deferred' the fix
    assert never_awaited == (mode == 'raise'), p.stderr


def test_stop_request_records_every_signal_and_never_raises():
    import os
    from wmm_control.interrupts import StopRequest
    stop = StopRequest().install()
    try:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGINT)       # the terminal's Ctrl-C ...
        os.kill(os.getpid(), signal.SIGINT)       # ... and the launch forwarding it
        os.kill(os.getpid(), signal.SIGTERM)      # a systemd stop
        for _ in range(100):                       # Python runs the handler between bytecodes
            if len(stop.signalled) == 3:
                break
        assert stop.requested and stop.signalled == [signal.SIGINT, signal.SIGINT, signal.SIGTERM]
    finally:
        stop.restore()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


_AFTER_MAIN = r'''
import os, signal, sys, time
from wmm_control.deps import run_guarded
code = run_guarded('os:getpid')
# main() is over: the interpreter's finalisation must not be killed by a late second Ctrl-C
os.kill(os.getpid(), signal.SIGINT)
time.sleep(0.2)
print('after main: still here', flush=True)
'''

_IN_IMPORT = r'''
import os, signal, sys, types
from wmm_control.deps import run_guarded
mod = types.ModuleType('slow_import')
sys.modules['wmm_slow_import'] = mod
def main():
    os.kill(os.getpid(), signal.SIGTERM)          # before main() installs any handling of its own
    import time
    time.sleep(5)
    return 3
mod.main = main
sys.exit(run_guarded('wmm_slow_import:main'))
'''


def test_a_signal_after_main_or_before_its_own_handling_ends_the_executable_quietly():
    r = subprocess.run([sys.executable, '-c', _AFTER_MAIN], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and 'still here' in r.stdout, (r.returncode, r.stdout, r.stderr)
    r = subprocess.run([sys.executable, '-c', _IN_IMPORT], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stderr == '', (r.returncode, r.stderr)
