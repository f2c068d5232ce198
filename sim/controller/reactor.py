"""A single-threaded socket reactor: listeners and connections served between simulation ticks.

The rig runs one thread: it serves sockets with `Reactor.serve_until(deadline_ns)` and steps the
simulation at each deadline. `select.select` is used (microsecond timeouts; epoll rounds up to
milliseconds, which would cost up to 1 ms of jitter at 500 Hz). Sends never block: a client
that does not drain its socket has droppable packets discarded once its backlog is full.
"""

from __future__ import annotations

import contextlib
import logging
import selectors
import socket
import time
from collections.abc import Callable

_log = logging.getLogger(__name__)

_RECV_BYTES = 65536
_MAX_BACKLOG_BYTES = 256 * 1024


class Connection:
    """One accepted client socket; subclasses implement `on_data`."""

    def __init__(self, sock: socket.socket, reactor: Reactor) -> None:
        self.sock = sock
        self.reactor = reactor
        self.peer = sock.getpeername()
        self.closed = False
        self._backlog = bytearray()
        self.dropped_packets = 0

    def on_data(self, data: bytes) -> None:
        raise NotImplementedError

    def on_close(self) -> None:
        """Called once when the connection closes (either side)."""

    def send(self, data: bytes, *, droppable: bool = False) -> None:
        """Queue bytes; a droppable packet is discarded while the backlog is over its bound."""
        if self.closed:
            return
        if droppable and len(self._backlog) > _MAX_BACKLOG_BYTES:
            self.dropped_packets += 1
            return
        if not self._backlog:
            try:
                sent = self.sock.send(data)
            except BlockingIOError:
                sent = 0
            except OSError:
                self.close()
                return
            if sent == len(data):
                return
            data = data[sent:]
        self._backlog += data
        self.reactor.want_write(self, True)

    def flush(self) -> None:
        try:
            sent = self.sock.send(self._backlog)
        except BlockingIOError:
            return
        except OSError:
            self.close()
            return
        del self._backlog[:sent]
        if not self._backlog:
            self.reactor.want_write(self, False)

    def read(self) -> None:
        try:
            data = self.sock.recv(_RECV_BYTES)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:
            self.close()
            return
        self.on_data(data)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.reactor.forget(self)
        with contextlib.suppress(OSError):
            self.sock.close()
        self.on_close()


ConnectionFactory = Callable[[socket.socket, "Reactor"], Connection]


class Listener:
    """A listening loopback socket that turns accepted clients into connections."""

    def __init__(self, host: str, port: int, factory: ConnectionFactory, name: str) -> None:
        self.name = name
        self.factory = factory
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        # SO_REUSEADDR lets a new rig reuse an address whose old connections linger in
        # TIME_WAIT; on Linux it still refuses a port another socket is listening on.
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.listen(16)
        self.sock.setblocking(False)
        self.connections: list[Connection] = []

    def accept(self, reactor: Reactor) -> None:
        try:
            sock, _addr = self.sock.accept()
        except BlockingIOError:
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn = self.factory(sock, reactor)
        self.connections.append(conn)
        reactor.watch(conn)
        _log.debug("%s: accepted %s", self.name, conn.peer)

    def live(self) -> list[Connection]:
        self.connections = [c for c in self.connections if not c.closed]
        return self.connections

    def close(self) -> None:
        for conn in list(self.connections):
            conn.close()
        with contextlib.suppress(OSError):
            self.sock.close()


class Reactor:
    """Dispatches readable/writable events for listeners and connections."""

    def __init__(self) -> None:
        self._selector = selectors.SelectSelector()
        self.listeners: list[Listener] = []

    def listen(self, host: str, port: int, factory: ConnectionFactory, name: str) -> Listener:
        listener = Listener(host, port, factory, name)
        self.listeners.append(listener)
        self._selector.register(listener.sock, selectors.EVENT_READ, listener)
        return listener

    def watch(self, conn: Connection) -> None:
        self._selector.register(conn.sock, selectors.EVENT_READ, conn)

    def want_write(self, conn: Connection, on: bool) -> None:
        events = selectors.EVENT_READ | (selectors.EVENT_WRITE if on else 0)
        with contextlib.suppress(KeyError, ValueError):
            self._selector.modify(conn.sock, events, conn)

    def forget(self, conn: Connection) -> None:
        with contextlib.suppress(KeyError, ValueError):
            self._selector.unregister(conn.sock)

    def serve_until(self, deadline_ns: int) -> None:
        """Serve socket events until the monotonic deadline (returns at or just after it).

        A deadline already past still gets one pass over the ready sockets: a real controller
        reads its inputs every cycle, and a starved emulator that stepped without reading
        would see clients fall silent that did send (the RTDE watchdog would trip on them)."""
        first = True
        while True:
            remaining_s = (deadline_ns - time.monotonic_ns()) / 1e9
            if remaining_s <= 0 and not first:
                return
            first = False
            for key, events in self._selector.select(max(remaining_s, 0.0)):
                target = key.data
                if isinstance(target, Listener):
                    target.accept(self)
                    continue
                if events & selectors.EVENT_WRITE:
                    target.flush()
                if events & selectors.EVENT_READ and not target.closed:
                    target.read()

    def close(self) -> None:
        for listener in self.listeners:
            listener.close()
        self._selector.close()
