"""The bag writer in a child process: the recorder serialises and pipes, the MCAP is written on another core.

Why (issue 15): in the composed lockstep (``make sim``) the recorder runs in the step's process, and
putting each message into the MCAP chunk (:class:`~wmm_sim.bag.writer.BagWriter`, ~5 us of Python a
message, 15 messages a step) sits on the step's path while the machine's second core idles. Here the
recorder's side only appends each message's frame (one ``struct.pack``) to a buffer and writes the
buffer to the child's stdin once it passes :data:`PIPE_BATCH` bytes (and at every flush, add_topic, close);
the child (``python -m wmm_sim.bag.writer_process``) writes the same bag with a BagWriter, so the file
is byte for byte what the in-process writer writes (``test_bag_writer_process``).

Protocol, on the child's stdin: frames ``<B op><I n>`` + n bytes of payload. ``MESSAGE``: ``<H channel>
<Q log_time><Q publish_time>`` + the CDR; ``ADD_TOPIC`` / ``CUSTOM_DATA``: JSON; ``FLUSH``; ``CLOSE``.
The child answers ``ADD_TOPIC`` and ``CLOSE`` (and its start) with one JSON line on its stdout, ``{"ok":
...}`` or ``{"error": "..."}``; a failed write or flush (disk full, bag removed) is an ``error`` line at
once, after which the child writes nothing more and the next call of the parent raises
:class:`~wmm_sim.bag.writer.BagWriteError` with it (the recorder then stops recording and says so).

Crash and signal safety: the child ignores SIGINT and SIGTERM (a Ctrl-C reaches the whole process group;
the recorder closes the bag itself) and treats the end of its stdin as CLOSE, so a parent killed with
SIGKILL leaves a closed bag (summary and exact metadata.yaml) of everything it had piped; what it had not
(under PIPE_BATCH bytes, about ten 100 Hz steps of make sim) is lost, as the in-process writer's open
chunk (up to its last flush) is. A child that falls behind blocks the parent's write: nothing is dropped.
"""
from __future__ import annotations

import json
import os
import select
import signal
import struct
import subprocess
import sys
from pathlib import Path
from typing import Dict, Iterable, Optional

from .writer import DEFAULT_CHUNK_SIZE, BagWriteError

__all__ = ['BagWriterProcess', 'PIPE_BATCH']

#: bytes buffered before they are written to the child (make sim: ~2.8 kB a 100 Hz step)
PIPE_BATCH = 32768
#: how long close() waits for the child to write the summary and exit
CLOSE_TIMEOUT_S = 60.0

_HEAD = struct.Struct('<BI')                 # op, payload length
_MESSAGE_BODY = struct.Struct('<HQQ')        # a MESSAGE payload before its CDR: channel, log time, publish time
_MESSAGE = struct.Struct('<' + _HEAD.format[1:] + _MESSAGE_BODY.format[1:])   # both in one pack
OP_MESSAGE, OP_ADD_TOPIC, OP_CUSTOM_DATA, OP_FLUSH, OP_CLOSE = 1, 2, 3, 4, 5


class BagWriterProcess:
    """What :class:`~wmm_sim.bag.writer.BagWriter` offers the recorder (``add_topic``, ``writer_for``,
    ``write``, ``set_custom_data``, ``flush``, ``close``), the writing done by a child process. Raises
    BagWriteError as BagWriter does (a bag directory that exists and is not empty: at construction)."""

    def __init__(self, bag_dir, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 custom_data: Optional[Dict[str, str]] = None, ros_distro: str = 'jazzy'):
        self.path = Path(bag_dir)
        self.file_name = f'{self.path.name}_0.mcap'
        cfg = {'path': str(self.path), 'chunk_size': int(chunk_size), 'custom_data': dict(custom_data or {}),
               'ros_distro': ros_distro}
        self._proc = subprocess.Popen([sys.executable, '-m', __name__, json.dumps(cfg)],
                                      stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=0)
        self._fd = self._proc.stdin.fileno()
        self._buf = bytearray()
        self._channels: Dict[str, int] = {}
        self._error: Optional[str] = None
        self._closed = False
        try:
            self._answer()
        except BagWriteError:
            self._proc.wait(timeout=CLOSE_TIMEOUT_S)
            raise

    # -- the pipe ------------------------------------------------------------------------------
    def _fail(self, why: str) -> None:
        self._error = self._error or why
        raise BagWriteError(self._error)

    def _send(self) -> None:
        """Write the buffered frames to the child (blocks while it catches up)."""
        # Sent or not, the buffer is emptied first (after a failure nothing is kept), from a copy: a view
        # of the shared buffer that a profiler or debugger kept alive (CPython's frame.f_locals snapshot)
        # would make clear() raise BufferError; the copy is ~1 us for PIPE_BATCH bytes
        data = bytes(self._buf)
        self._buf.clear()
        if self._error:
            self._fail(self._error)
        self._poll()
        view = memoryview(data)
        try:
            while view:
                view = view[os.write(self._fd, view):]
        except OSError as exc:      # BrokenPipeError: the child is gone
            self._fail(f'the bag writer process for {self.path} is gone ({exc}; exit code '
                       f'{self._proc.poll()})')

    def _line(self) -> dict:
        raw = self._proc.stdout.readline()
        if not raw:
            self._fail(f'the bag writer process for {self.path} exited (code {self._proc.wait()}) '
                       'without an answer')
        return json.loads(raw)

    def _poll(self) -> None:
        """An error the child reported since (a failed write): raise it."""
        out = self._proc.stdout
        while select.select([out], [], [], 0)[0]:
            ans = self._line()
            if 'error' in ans:
                self._fail(ans['error'])

    def _answer(self) -> dict:
        ans = self._line()
        if 'error' in ans:
            self._fail(ans['error'])
        return ans

    def _frame(self, op: int, payload: bytes = b'') -> None:
        if self._closed:
            raise BagWriteError(f'bag {self.path} is closed')
        self._buf += _HEAD.pack(op, len(payload))
        self._buf += payload

    # -- BagWriter's interface -------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str, offered_qos_profiles: Iterable[Dict] = (),
                  type_description_hash: Optional[str] = None, definition: Optional[str] = None,
                  serialization_format: str = 'cdr') -> None:
        if name in self._channels:
            return
        self._frame(OP_ADD_TOPIC, json.dumps({
            'name': name, 'type_name': type_name, 'offered_qos_profiles': [dict(p) for p in offered_qos_profiles],
            'type_description_hash': type_description_hash, 'definition': definition,
            'serialization_format': serialization_format}).encode())
        self._send()
        self._channels[name] = self._answer()['ok']

    def writer_for(self, topic: str):
        """``f(log_time_ns, data, publish_time_ns)`` for one added topic: one frame into the buffer."""
        channel = self._channels.get(topic)
        if channel is None:
            raise BagWriteError(f'topic {topic} was not added to bag {self.path}')
        buf, pack, send = self._buf, _MESSAGE.pack, self._send

        def write(t: int, data, pt: int) -> None:
            if self._closed:
                raise BagWriteError(f'bag {self.path} is closed')
            buf.extend(pack(OP_MESSAGE, _MESSAGE_BODY.size + len(data), channel, t, pt))
            buf.extend(data)
            if len(buf) >= PIPE_BATCH:
                send()
        return write

    def write(self, topic: str, log_time_ns: int, data: bytes, publish_time_ns: Optional[int] = None) -> None:
        t = int(log_time_ns)
        self.writer_for(topic)(t, data, t if publish_time_ns is None else int(publish_time_ns))

    def set_custom_data(self, key: str, value: str) -> None:
        self._frame(OP_CUSTOM_DATA, json.dumps([str(key), str(value)]).encode())

    def flush(self) -> None:
        """Pipe what is buffered and have the child close its chunk, flush the file and rewrite
        metadata.yaml (not waited for: a failure is raised by the next call)."""
        if self._closed:
            return
        self._frame(OP_FLUSH)
        self._send()

    def close(self) -> None:
        """Everything piped, the summary and the final metadata.yaml written, the child gone. Idempotent."""
        if self._closed:
            return
        try:
            self._frame(OP_CLOSE)
            self._send()
            self._answer()
        finally:
            self._closed = True
            try:
                self._proc.stdin.close()
            except OSError:
                pass
            try:
                self._proc.wait(timeout=CLOSE_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
            self._proc.stdout.close()

    def __enter__(self) -> 'BagWriterProcess':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---------------------------------------------------------------------------------- the child
def serve(cfg: dict, inp, out) -> int:
    """The child's loop: frames from ``inp`` into a BagWriter; answers on ``out``. 0 when closed cleanly."""
    from .writer import BagWriter

    def answer(**kw) -> None:
        out.write((json.dumps(kw) + '\n').encode())
        out.flush()
    try:
        w = BagWriter(cfg['path'], chunk_size=cfg['chunk_size'], custom_data=cfg['custom_data'],
                      ros_distro=cfg['ros_distro'])
    except (OSError, BagWriteError) as exc:
        answer(error=str(exc))
        return 1
    answer(ok=True)
    writers = []               # channel number -> writer_for(topic)
    error = None
    head, msg = _HEAD.size, _MESSAGE_BODY
    while True:
        h = inp.read(head)            # a blocking buffered read: all n bytes, or fewer at the end
        if len(h) < head:                  # end of input (the parent closed it, or died): close the bag
            break
        op, n = _HEAD.unpack(h)
        payload = inp.read(n)
        if len(payload) < n:
            break
        if op == OP_CLOSE:
            break
        if error is not None:              # a failed write: nothing more goes into the bag
            if op == OP_ADD_TOPIC:
                answer(error=error)
            continue
        try:
            if op == OP_MESSAGE:
                ch, t, pt = msg.unpack_from(payload)
                writers[ch](t, payload[msg.size:], pt)
            elif op == OP_ADD_TOPIC:
                a = json.loads(payload)
                w.add_topic(a['name'], a['type_name'], a['offered_qos_profiles'],
                            type_description_hash=a['type_description_hash'], definition=a['definition'],
                            serialization_format=a['serialization_format'])
                writers.append(w.writer_for(a['name']))
                answer(ok=len(writers) - 1)
            elif op == OP_CUSTOM_DATA:
                w.set_custom_data(*json.loads(payload))
            elif op == OP_FLUSH:
                w.flush()
            else:
                raise BagWriteError(f'unknown frame {op}')
        except (OSError, BagWriteError, ValueError, KeyError, IndexError) as exc:
            error = f'writing {cfg["path"]} failed: {exc}'
            answer(error=error)
    try:
        w.close()
    except (OSError, BagWriteError) as exc:
        error = error or f'closing {cfg["path"]} failed: {exc}'
    if error is None:
        answer(ok=True)
    else:
        answer(error=error)
    return 0 if error is None else 1


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # the recorder closes the bag itself on Ctrl-C / SIGTERM (sent to the whole process group): the
    # child goes on until its input ends
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        return serve(json.loads(argv[0]), sys.stdin.buffer, sys.stdout.buffer)
    except BrokenPipeError:      # the parent is gone before reading an answer: the bag is closed anyway
        return 1


if __name__ == '__main__':
    sys.exit(main())
