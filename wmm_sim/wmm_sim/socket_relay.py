"""A byte relay between a TCP port on 127.0.0.1 and a Unix socket file. ROS-free.

Why: ``make sim`` runs in a private network namespace (``scripts/localnet.sh``), whose 127.0.0.1 is its
own, so the host's browser cannot reach the Foxglove server of ``--view`` there. A Unix socket file is
not bound to a network namespace, so two relays carry a host connection in, with no privilege and
without any interface but loopback on either side:

    host browser -> 127.0.0.1:PORT (host)  --tcp-to-unix-->  view.sock  --unix-to-tcp-->  127.0.0.1:PORT (sim ns)

``make sim`` (scripts/sim.sh) starts the host half before entering the namespace; ``run_sim --view``
runs the namespace half in a thread. Each accepted connection gets its own pair of pump threads.

    python -m wmm_sim.socket_relay tcp-to-unix --port 8765 --socket /path/view.sock
"""
from __future__ import annotations

import argparse
import os
import signal
import socket
import sys
import threading
from typing import Callable, Optional, Sequence

HOST = '127.0.0.1'


def _pump(src: socket.socket, dst: socket.socket) -> None:
    try:
        while True:
            data = src.recv(65536)
            if not data:
                break
            dst.sendall(data)
    except OSError:
        pass
    finally:
        for s, how in ((dst, socket.SHUT_WR), (src, socket.SHUT_RD)):
            try:
                s.shutdown(how)
            except OSError:
                pass


class Relay:
    """Accept on ``listener``; for each connection, ``connect()`` the other side and pump both ways."""

    def __init__(self, listener: socket.socket, connect: Callable[[], socket.socket], name: str,
                 on_error: Callable[[str], None] = lambda m: print(m, file=sys.stderr, flush=True)):
        self.listener = listener
        self.connect = connect
        self.name = name
        self.on_error = on_error
        self.connections = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._accept_loop, name=name, daemon=True)

    def start(self) -> 'Relay':
        self._thread.start()
        return self

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self.listener.accept()
            except OSError:
                break                     # closed by stop()
            try:
                upstream = self.connect()
            except OSError as exc:
                self.on_error(f'{self.name}: cannot reach the other side: {exc.strerror or exc}')
                client.close()
                continue
            self.connections += 1
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=_pump, args=(a, b), daemon=True).start()

    def stop(self) -> None:
        self._stop.set()
        try:
            self.listener.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.listener.close()


def tcp_to_unix(port: int, path: str) -> Relay:
    """Host half: listen on 127.0.0.1:``port``, connect to the Unix socket ``path`` per connection."""
    lst = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    lst.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    lst.bind((HOST, int(port)))
    lst.listen(16)

    def connect():
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(path)
        return s
    return Relay(lst, connect, f'relay {HOST}:{lst.getsockname()[1]} -> {path}')


def unix_to_tcp(path: str, port: int) -> Relay:
    """Namespace half: listen on the Unix socket ``path``, connect to 127.0.0.1:``port`` per connection."""
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass
    lst = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    lst.bind(path)
    os.chmod(path, 0o600)                 # only this user may come in
    lst.listen(16)
    return Relay(lst, lambda: socket.create_connection((HOST, int(port)), timeout=10),
                 f'relay {path} -> {HOST}:{port}')


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog='python -m wmm_sim.socket_relay', description=__doc__.split('\n')[0])
    ap.add_argument('mode', choices=('tcp-to-unix', 'unix-to-tcp'))
    ap.add_argument('--port', type=int, required=True, help='TCP port on 127.0.0.1')
    ap.add_argument('--socket', required=True, help='Unix socket file')
    a = ap.parse_args(argv)
    if not 1 <= a.port <= 65535:
        print(f'socket_relay: port {a.port} is not valid; valid values: 1..65535', file=sys.stderr)
        return 2
    try:
        relay = tcp_to_unix(a.port, a.socket) if a.mode == 'tcp-to-unix' else unix_to_tcp(a.socket, a.port)
    except OSError as exc:
        print(f'socket_relay: cannot listen ({a.mode}, port {a.port}, {a.socket}): {exc.strerror or exc}',
              file=sys.stderr, flush=True)
        return 1
    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    relay.start()
    print(f'socket_relay: {relay.name}', flush=True)
    done.wait()
    relay.stop()
    return 0


if __name__ == '__main__':
    sys.exit(main())
