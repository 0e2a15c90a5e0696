"""A deadline on a process's own exit, enforced from C: past it the process ends with the exit status
it had already decided, whatever its threads are doing.

Why: Fast DDS 2.14 (rmw_fastrtps 8.4, ROS 2 Jazzy) can livelock while it deletes a participant. rmw's
``destroy_participant`` calls ``DomainParticipant::set_listener(nullptr)``, which waits, with an
infinite timeout, until no discovery callback is in flight; that wait overflows inside libstdc++ and
spins, re-taking the participant's mutex, and the callback in flight (a remote endpoint discovered or
removed at that moment, e.g. by another node shutting down at the same time) waits for that mutex
forever. Seen here with gdb (main thread in ``set_listener`` under ``rclpy Node.destroy_node``, the
receive thread in ``onWriterDiscovery`` on the mutex), and twice in CI as a short-lived process that
printed its result and never ended. rclpy holds the GIL through that call, so no Python thread, timer
or signal handler can run: only C can. ``end_process_after`` arms two C-level timers:

- ``faulthandler.dump_traceback_later``: every thread's Python stack to stderr (where it hung);
- a POSIX timer with ``SIGEV_THREAD`` whose notify function is libc's ``_exit`` and whose value is the
  exit status: glibc calls ``_exit(status)`` on a fresh thread, no Python involved.

Arm it only once nothing is left to save (bags closed, results printed and flushed): ``_exit`` skips
every clean-up. A process that ends in time is not affected (the timers die with it). ROS-free.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import faulthandler
import sys

TEARDOWN_DEADLINE_S = 10.0   # DDS teardown takes 2-6 ms here; a loaded CI machine far less than this
DUMP_LEAD_S = 1.0            # the stacks are written this long before the exit

_CLOCK_MONOTONIC = 1
_SIGEV_THREAD = 2
_armed = []                  # keeps the timer ids (and the ctypes objects) alive


class _SigevThread(ctypes.Structure):
    _fields_ = [('function', ctypes.c_void_p), ('attribute', ctypes.c_void_p)]


class _SigevUnion(ctypes.Union):
    _fields_ = [('pad', ctypes.c_int * 12), ('thread', _SigevThread)]


class _Sigevent(ctypes.Structure):
    """``struct sigevent`` of Linux (glibc, 64-bit): sigval, signo, notify, then the 48-byte union."""
    _fields_ = [('value', ctypes.c_void_p), ('signo', ctypes.c_int), ('notify', ctypes.c_int),
                ('un', _SigevUnion)]


class _Timespec(ctypes.Structure):
    _fields_ = [('sec', ctypes.c_long), ('nsec', ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [('interval', _Timespec), ('value', _Timespec)]


def _libc_with_timers():
    """libc (glibc >= 2.34 has timer_create) or librt, with ``_exit``; None if not on such a system."""
    if not sys.platform.startswith('linux') or ctypes.sizeof(ctypes.c_void_p) != 8:
        return None, None
    libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
    timers = libc
    if not hasattr(libc, 'timer_create'):
        rt = ctypes.util.find_library('rt')
        timers = ctypes.CDLL(rt, use_errno=True) if rt else None
    if timers is None or not hasattr(timers, 'timer_create'):
        return None, None
    return libc, timers


def end_process_after(status: int, after_s: float = TEARDOWN_DEADLINE_S) -> bool:
    """From now on this process ends by ``after_s`` seconds with exit status ``status``, its Python
    stacks written to stderr ``DUMP_LEAD_S`` before. A later call replaces the deadline. True if the
    exit timer is armed; False where it cannot be (not Linux/glibc): then faulthandler alone ends it,
    with status 1."""
    if not 0 <= int(status) <= 255 or not after_s > DUMP_LEAD_S:
        raise ValueError(f'exit status {status!r} must be 0-255 and the deadline {after_s!r} s > {DUMP_LEAD_S} s')
    for stream in (sys.stdout, sys.stderr):       # what was printed stays printed: _exit flushes nothing
        try:
            stream.flush()
        except (AttributeError, ValueError, OSError):
            pass
    libc, timers = _libc_with_timers()
    if libc is None:
        faulthandler.dump_traceback_later(after_s, exit=True)
        return False
    faulthandler.dump_traceback_later(after_s - DUMP_LEAD_S, exit=False)   # replaces an earlier one
    while _armed:                                 # so does this exit: the last status decided counts
        timers.timer_delete(_armed.pop()[0])
    sev = _Sigevent()
    sev.notify = _SIGEV_THREAD
    sev.value = int(status)                       # union sigval: _exit reads its int from it
    sev.un.thread.function = ctypes.cast(libc._exit, ctypes.c_void_p).value
    timer_id = ctypes.c_void_p()
    if timers.timer_create(_CLOCK_MONOTONIC, ctypes.byref(sev), ctypes.byref(timer_id)) != 0:
        faulthandler.dump_traceback_later(after_s, exit=True)
        return False
    whole = int(after_s)
    spec = _Itimerspec(value=_Timespec(whole, int((after_s - whole) * 1e9)))
    if timers.timer_settime(timer_id, 0, ctypes.byref(spec), None) != 0:
        faulthandler.dump_traceback_later(after_s, exit=True)
        return False
    _armed.append((timer_id, sev, spec))
    return True


_owner = []                  # non-empty once an executable's entry point owns this process


def own_process() -> None:
    """Called by the executables' entry point (``wmm_control.deps.run_guarded``): this process is a
    WMM executable, whose teardown may be bounded. A main() called in another process (a test, a
    benchmark) never arms a deadline that would end its caller."""
    _owner.append(True)


def owns_process() -> bool:
    """Whether a WMM executable's entry point owns this process (:func:`own_process`)."""
    return bool(_owner)


def teardown_deadline(status: int, after_s: float = TEARDOWN_DEADLINE_S) -> bool:
    """In a WMM executable: :func:`end_process_after` (the status it decided; its teardown of DDS
    may take ``after_s`` s at most). Elsewhere nothing; False."""
    return bool(_owner) and end_process_after(status, after_s)


def cancel() -> None:
    """Disarm the deadline: the teardown it bounded is over and the process has more to do (make
    sim's runner writes its results after its probe node is gone)."""
    faulthandler.cancel_dump_traceback_later()
    if _armed:
        _, timers = _libc_with_timers()
        while _armed:
            timers.timer_delete(_armed.pop()[0])
