"""serial_link I/O on the port's descriptor (ROS-free; a pseudo-terminal stands in for the board)."""
import os
import tty

import pytest

from wmm_drivers import protocol as P
from wmm_drivers import serial_link as SL


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(slave, False)
    yield master, slave
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def test_write_all_delivers_every_byte(pty_pair):
    master, slave = pty_pair
    data = b''.join(P.encode(P.WheelTorqueCmd(k, 0.1 * k, -0.1 * k)) for k in range(20))
    SL.write_all(slave, data, timeout=1.0)
    got = b''
    while len(got) < len(data):
        got += os.read(master, 4096)
    assert got == data


def test_a_completed_write_is_never_a_timeout(pty_pair, monkeypatch):
    """pyserial raised 'Write timeout' after a write that had gone through when the call took longer
    than the timeout (a thread waiting for the GIL): the port was then treated as lost."""
    master, slave = pty_pair
    real_write = os.write
    clock = [0.0]

    def slow_write(fd, data):
        clock[0] += 10.0                         # the write call 'took' 10 s
        return real_write(fd, data)
    monkeypatch.setattr(SL.os, 'write', slow_write)
    monkeypatch.setattr(SL.time, 'monotonic', lambda: clock[0])
    SL.write_all(slave, b'\x01\x02\x03', timeout=0.02)
    assert os.read(master, 16) == b'\x01\x02\x03'


def test_a_device_that_stops_reading_times_out(pty_pair):
    master, slave = pty_pair                     # nobody reads the master: the tty buffer fills up
    with pytest.raises(TimeoutError, match='not accepted'):
        SL.write_all(slave, bytes(1 << 20), timeout=0.05)


def test_a_closed_descriptor_raises_oserror(pty_pair):
    master, slave = pty_pair
    os.close(slave)
    with pytest.raises(OSError):
        SL.write_all(slave, b'x', timeout=0.05)


def test_stop_wakes_the_reader_blocked_in_select(tmp_path):
    from wmm_sim import emulators as E
    emu = E.TouchBoardEmulator(str(tmp_path / 'touch')).start()
    link = SL.BoardLink(emu.path, 115200, P.BoardKind.TOUCH, idle_timeout=600.0)
    try:
        link.connect()
        link.start()                              # not streaming: the reader sits in select()
        thread = link._thread
        link.stop()                               # joins for at most 2 s; the idle timeout is 600 s
        assert not thread.is_alive()
    finally:
        link.close()
        emu.stop()


def test_the_host_sends_the_1hz_heartbeat_protocol_md_specifies(tmp_path):
    """protocol.md: Heartbeat 'both' directions at 1 Hz; the board counts the host's."""
    from wmm_test_support.graph_probe import wait_until
    from wmm_sim import emulators as E
    emu = E.TouchBoardEmulator(str(tmp_path / 'touch')).start()
    link = SL.BoardLink(emu.path, 115200, P.BoardKind.TOUCH)
    try:
        link.connect()
        link.start()
        wait_until(lambda: emu.host_heartbeats >= 2, 10.0, None, 'two heartbeats from the host')
    finally:
        link.close()
        emu.stop()


def test_stop_waits_for_a_reader_stuck_in_a_reconnect_handshake(tmp_path):
    """The port vanished and came back as something that never answers the hello: the reader sits in
    the reconnect handshake (hello_timeout 30 s). stop() must end that thread, not leave it behind
    holding the (locked) port."""
    from wmm_test_support.graph_probe import wait_until
    from wmm_sim import emulators as E
    emu = E.TouchBoardEmulator(str(tmp_path / 'touch')).start()
    link = SL.BoardLink(emu.path, 115200, P.BoardKind.TOUCH, backoff_min=0.01, backoff_max=0.02)
    silent = None
    try:
        link.connect()
        link.hello_timeout = 30.0
        link.start()
        emu.stop()                                # port gone ...
        silent = E.EmulatedPort(str(tmp_path / 'touch'), 115200)   # ... back, but nobody answers
        wait_until(lambda: link.lost_reason != '', 10.0, None, 'the link to notice the lost port')
        wait_until(lambda: os.read(silent.master, 4096) if _readable(silent.master) else False, 10.0, None,
                   'the reader to be in the reconnect handshake (hello requests on the new port)')
        thread = link._thread
        link.stop()
        assert not thread.is_alive()
    finally:
        link.close()
        if silent is not None:
            silent.close()


def _readable(fd):
    import select
    return bool(select.select([fd], [], [], 0.05)[0])
