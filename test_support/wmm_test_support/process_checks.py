"""Checks of how a node process ended, shared by the packages' tests."""
from __future__ import annotations


def one_error_line(proc, exe: str, *words: str, timeout: float = 60.0) -> str:
    """A node refused its start-up parameters: exit non-zero, exactly one ``exe: ...`` line naming
    ``words``, no traceback; that line. ``proc``: a ``NodeProcess`` (a hang past ``timeout`` is ended
    with its stacks, see ``NodeProcess.wait``)."""
    proc.wait(timeout)
    proc.stop()
    log = proc.log()
    assert proc.popen.returncode not in (0, None), log
    lines = [ln for ln in log.splitlines() if ln.startswith(f'{exe}: ')]
    assert len(lines) == 1, log
    assert all(w in lines[0] for w in words), (words, log)
    assert 'Traceback' not in log, log
    return lines[0]
