"""A board link over pyserial: open + hello handshake, a reader thread, reconnect with backoff (ROS-free).

The driver nodes own one :class:`BoardLink` each. ``connect()`` (lifecycle configure) opens the port
and checks the board answers a :class:`~wmm_drivers.protocol.HelloRequest` with the expected board
kind; any failure raises :class:`LinkError` whose message is ONE sentence for the operator.
``start()`` (activate) runs a reader thread that decodes frames and hands each message to
``on_message``; when the port vanishes (USB unplugged, EIO) it calls ``on_lost(reason)``, then
reopens the same path with exponential backoff, redoes the handshake, re-enables streaming and calls
``on_reconnect(hello)`` -- the node never restarts.

While started the reader also sends the host's 1 Hz :class:`~wmm_drivers.protocol.Heartbeat`
(protocol.md; liveness only, it does not feed the board's motor watchdog), and a ``Hello`` that
arrives later (the answer to :meth:`resync`, which a driver sends when the stream of a board that reset
without its port vanishing stopped) is checked like the first one. ``stop()`` waits for the reader it
started: every blocking point of the reader (``select`` with the wake-up pipe, the 20 ms reads of a
reconnect handshake, the backoff wait) gives way to it within one read timeout. Every timeout here is
on ``time.monotonic`` (a wall-clock step moves none of them).

I/O after the handshake goes straight to the file descriptor (pyserial opens it non-blocking and sets
termios): the reader blocks in ``select`` on the port and a wake-up pipe (``stop()`` interrupts it at
once, otherwise it wakes only when bytes arrive or every ``idle_timeout`` s) and takes everything
available with one ``os.read``, so a frame is decoded and handed on in one pass, with no 1-byte read
and no polling. Writes use :func:`write_all`: ``os.write``, and only when the kernel buffer is full a
``select`` for writability, bounded by ``write_timeout``. (pyserial's ``write`` raises
``SerialTimeoutException`` after a *completed* write when the call itself took longer than the
timeout, e.g. when the writing thread waited for the GIL on a loaded machine; with a short timeout
that marked healthy ports as lost several times per minute.)
"""
from __future__ import annotations

import os
import select
import threading
import time
from typing import Callable, Optional

from wmm_drivers import protocol as P


class LinkError(Exception):
    """A link failure, worded as one sentence for the operator."""

    hello = None     # the board's Hello when it answered but is the wrong board or protocol version


def _open_serial(port: str, baud: int, timeout: float):
    import serial
    try:
        return serial.Serial(port=port, baudrate=baud, timeout=timeout, write_timeout=timeout,
                             exclusive=True)
    except serial.SerialException as exc:
        import os
        if 'lock' in str(exc):          # pyserial's exclusive flock failed (errno EAGAIN)
            reason = 'it is locked by another process'
        elif getattr(exc, 'errno', None):
            reason = os.strerror(exc.errno).lower()
        else:
            reason = str(exc).rstrip('.')
        raise LinkError(_with_hint(f'cannot open serial port {port} at {baud} baud: {reason}', port,
                                   getattr(exc, 'errno', None))) from None
    except (OSError, ValueError) as exc:
        raise LinkError(_with_hint(f'cannot open serial port {port} at {baud} baud: {exc}', port,
                                   getattr(exc, 'errno', None))) from None


def _with_hint(text: str, port: str, err) -> str:
    """``text`` + what to do (missing udev rule or group, busy port: wmm_drivers.port_diagnosis)."""
    from wmm_drivers.port_diagnosis import open_error_hint
    try:
        hint = open_error_hint(port, err)
    except Exception:     # a diagnosis must never hide the error itself
        hint = ''
    return f'{text}; {hint}.' if hint else f'{text}.'


def write_all(fd: int, data: bytes, timeout: float) -> None:
    """Write every byte of ``data`` to the non-blocking ``fd``; wait (``select``) only while the kernel
    buffer is full, at most ``timeout`` s in all. Raises ``TimeoutError`` when the device stops taking
    bytes and ``OSError`` (EIO, EBADF) when the port is gone."""
    view = memoryview(data)
    deadline = None
    while view:
        try:
            n = os.write(fd, view)
        except BlockingIOError:
            n = 0
        view = view[n:]
        if not view:
            return
        now = time.monotonic()
        if deadline is None:
            deadline = now + timeout
        if now >= deadline or not select.select([], [fd], [], deadline - now)[1]:
            raise TimeoutError(f'{len(view)} of {len(data)} bytes not accepted within {timeout * 1e3:.0f} ms')


class BoardLink:
    """One serial port talking to one board interface (see protocol.BoardKind)."""

    HEARTBEAT_PERIOD_S = 1.0

    def __init__(self, port: str, baud: int, board: P.BoardKind, *, hello_timeout: float = 1.0,
                 read_timeout: float = 0.02, write_timeout: float = 0.1, idle_timeout: float = 0.5,
                 backoff_min: float = 0.2, backoff_max: float = 2.0,
                 on_message: Optional[Callable[[P.Message], None]] = None,
                 on_lost: Optional[Callable[[str], None]] = None,
                 on_reconnect: Optional[Callable[[P.Hello], None]] = None,
                 clock: Callable[[], float] = time.monotonic):
        self.port, self.baud, self.board = port, int(baud), P.BoardKind(board)
        self.hello_timeout, self.read_timeout = hello_timeout, read_timeout
        self.write_timeout, self.idle_timeout = write_timeout, idle_timeout
        self.backoff_min, self.backoff_max = backoff_min, backoff_max
        self.on_message = on_message or (lambda m: None)
        self.on_lost = on_lost or (lambda r: None)
        self.on_reconnect = on_reconnect or (lambda h: None)
        self.clock = clock
        self.decoder = P.FrameDecoder()
        self.hello: Optional[P.Hello] = None
        self.reconnects = 0
        self.lost_reason = ''              # '' while connected
        self.last_reconnect_error = ''     # why the latest reopen attempt failed
        self.streaming = False
        self.heartbeats_sent = 0
        self.resyncs = 0                   # hello + StreamControl re-sent to a silent board
        self._t0 = clock()
        self._next_heartbeat = 0.0
        self._ser = None
        self._lock = threading.Lock()      # serialises writes and port replacement
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._wake_r, self._wake_w = os.pipe()     # stop() wakes the reader out of select()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)

    def __del__(self):
        for fd in (getattr(self, '_wake_r', None), getattr(self, '_wake_w', None)):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass

    # -- connection --------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._ser is not None and not self.lost_reason

    def connect(self) -> P.Hello:
        """Open the port and do the hello handshake; raises :class:`LinkError` (one sentence)."""
        ser = _open_serial(self.port, self.baud, self.read_timeout)
        try:
            hello = self._handshake(ser)
        except LinkError:
            ser.close()
            raise
        with self._lock:
            self._ser = ser
        self.hello = hello
        self.lost_reason = ''
        return hello

    def _handshake(self, ser, abort: Optional[threading.Event] = None) -> P.Hello:
        want = P.BOARD_NAMES[self.board]
        try:
            ser.reset_input_buffer()
            decoder = P.FrameDecoder()
            deadline = self.clock() + self.hello_timeout
            next_ask = 0.0
            while self.clock() < deadline:
                if abort is not None and abort.is_set():
                    raise LinkError(f'handshake on {self.port} abandoned: the link is stopping.')
                if self.clock() >= next_ask:
                    # a leading delimiter flushes any half frame the board may hold
                    write_all(ser.fileno(), b'\x00' + P.encode(P.HelloRequest()), self.write_timeout)
                    next_ask = self.clock() + 0.2
                for msg in decoder.feed(ser.read(256)):
                    if isinstance(msg, P.Hello):
                        problem = self.check_hello(msg)
                        if problem:
                            err = LinkError(problem)
                            err.hello = msg          # port_diagnosis: what the board said
                            raise err
                        return msg
        except LinkError:
            raise
        except Exception as exc:  # serial.SerialException, OSError, termios errors
            raise LinkError(f'serial port {self.port} failed during the handshake: {exc}.') from None
        garbled = ' (only garbled bytes came back: check the baud rate)' if decoder.bytes_in else ''
        raise LinkError(f'no {want} answered on {self.port} at {self.baud} baud within '
                        f'{self.hello_timeout:.1f} s{garbled}: wrong port, wrong baud rate or board '
                        f'not powered.')

    def check_hello(self, msg: P.Hello) -> str:
        """'' if ``msg`` is the board this link is for, else the operator sentence."""
        want = P.BOARD_NAMES[self.board]
        if msg.board != self.board:
            got = P.BOARD_NAMES.get(msg.board, f'unknown board id {msg.board}')
            return f'serial port {self.port} is the {got}, not the {want}: check the port parameter.'
        if msg.protocol_version != P.PROTOCOL_VERSION:
            return (f'the {want} on {self.port} speaks protocol version {msg.protocol_version}, this driver '
                    f'needs {P.PROTOCOL_VERSION}: update its firmware.')
        return ''

    def close(self) -> None:
        self.stop()
        with self._lock:
            ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except Exception:
                pass

    # -- io ----------------------------------------------------------------------------------
    def send(self, message: P.Message) -> bool:
        """Write one frame; False (never raises) when the port is down -- the reader reconnects."""
        data = P.encode(message)
        with self._lock:
            ser = self._ser
            if ser is None or self.lost_reason:
                return False
            try:
                write_all(ser.fileno(), data, self.write_timeout)
                return True
            except Exception as exc:
                self._mark_lost(f'write failed: {exc}')
                return False

    def set_streaming(self, enable: bool) -> bool:
        self.streaming = enable
        return self.send(P.StreamControl(1 if enable else 0))

    def resync(self) -> bool:
        """A board that reset with its port open is silent (firmware rule 3): ask who it is again and
        re-enable its stream (a leading delimiter flushes any half frame it holds)."""
        self.resyncs += 1
        with self._lock:
            ser = self._ser
            if ser is None or self.lost_reason:
                return False
            try:
                write_all(ser.fileno(), b'\x00' + P.encode(P.HelloRequest()), self.write_timeout)
            except Exception as exc:
                self._mark_lost(f'write failed: {exc}')
                return False
        return self.set_streaming(True) if self.streaming else True

    def _heartbeat(self) -> None:
        now = self.clock()
        if now < self._next_heartbeat:
            return
        self._next_heartbeat = now + self.HEARTBEAT_PERIOD_S
        if self.send(P.Heartbeat(int((now - self._t0) * 1000) & 0xFFFFFFFF, 0)):
            self.heartbeats_sent += 1

    def _mark_lost(self, reason: str) -> None:
        if not self.lost_reason:
            self.lost_reason = reason or 'port lost'

    # -- reader thread -----------------------------------------------------------------------
    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        try:
            while os.read(self._wake_r, 64):
                pass
        except OSError:              # empty (EAGAIN)
            pass
        self._next_heartbeat = 0.0
        self._thread = threading.Thread(target=self._run, name=f'link-{self.port}', daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        try:
            os.write(self._wake_w, b'x')
        except OSError:              # pipe full: the reader is awake anyway
            pass
        t = self._thread
        if t is not None and t is not threading.current_thread():
            # every wait of the reader gives way to _stop within one read timeout (module docstring):
            # wait for it, so no thread is left holding (and later reopening) the locked port
            t.join()
        self._thread = None

    def _read_available(self, fd: int) -> bytes:
        """Block until bytes arrive (or stop() / idle_timeout / the next heartbeat is due), then return
        all of them (b'' if none)."""
        wait = max(0.0, min(self.idle_timeout, self._next_heartbeat - self.clock()))
        ready = select.select([fd, self._wake_r], [], [], wait)[0]
        if fd not in ready:
            return b''
        try:
            data = os.read(fd, 4096)
        except BlockingIOError:
            return b''
        if not data:   # readable with nothing to read: the other end is gone (a closed pty, unplugged USB)
            raise OSError('device reports readiness to read but returned no data (device disconnected?)')
        return data

    def _run(self) -> None:
        backoff = self.backoff_min
        reported = False
        while not self._stop.is_set():
            ser = self._ser
            if ser is not None and not self.lost_reason:
                try:
                    data = self._read_available(ser.fileno())
                except Exception as exc:  # vanished port: OSError(EIO), EBADF, closed under us
                    self._mark_lost(f'read failed: {exc}')
                    continue
                if data:
                    for msg in self.decoder.feed(data):
                        if isinstance(msg, P.Hello):       # the answer to resync(): still our board?
                            problem = self.check_hello(msg)
                            if problem:
                                self._mark_lost(problem)
                                break
                            self.hello = msg
                        try:
                            self.on_message(msg)
                        except Exception:  # a callback bug must not kill the link
                            pass
                self._heartbeat()
                continue
            if not reported:
                reported = True
                with self._lock:
                    old, self._ser = self._ser, None
                if old is not None:
                    try:
                        old.close()
                    except Exception:
                        pass
                self.on_lost(self.lost_reason or 'port closed')
                backoff = self.backoff_min
            if self._stop.wait(backoff):
                return
            backoff = min(backoff * 2.0, self.backoff_max)
            ser = None
            try:
                ser = _open_serial(self.port, self.baud, self.read_timeout)
                hello = self._handshake(ser, abort=self._stop)
            except LinkError as exc:
                self.last_reconnect_error = str(exc)
                if ser is not None:
                    try:
                        ser.close()
                    except Exception:
                        pass
                continue
            self.decoder.reset()
            self.last_reconnect_error = ''
            with self._lock:
                self._ser = ser
                self.lost_reason = ''
            self.hello = hello
            self.reconnects += 1
            self._next_heartbeat = 0.0
            reported = False
            if self.streaming:
                self.send(P.StreamControl(1))
            try:
                self.on_reconnect(hello)
            except Exception:
                pass
