"""A single-threaded socket reactor: listeners and connections served between simulation ticks.

The rig runs one thread: it serves sockets with `Reactor.serve_until(deadline_ns)` and steps the
simulation at each deadline. `select.select` is used (microsecond timeouts; epoll rounds up to
milliseconds, which would cost up to 1 ms of jitter at 500 Hz). Sends never block: a client
that does not drain its socket has droppable packets discarded once its backlog is full.

Hostile clients (issue 13) cannot take the rig down or make it late:

* input is parsed in time slices, round robin over the connections with complete items, for
  at most a budget of each cycle and never past its deadline; a connection with unparsed items
  is not read from (TCP pushes back on its sender), so each holds at most one recv and one
  partial item;
* each protocol bounds its items (`Connection.consume`) and closes a connection whose item
  is too large; a client that reads none of its replies is closed once they pile up;
* accept() errors, a client gone before it is served, too many connections (each listener has
  a cap; `select` handles descriptors below 1024) and any error raised while serving one
  connection close that one connection with a warning; the listener and the others go on.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import selectors
import socket
import time
from collections import deque
from collections.abc import Callable
from typing import Any

_log = logging.getLogger(__name__)

_RECV_BYTES = 65536
#: Droppable packets (data streams) are discarded while this much output is queued.
_MAX_BACKLOG_BYTES = 256 * 1024
#: A client with this much unread output (replies it never reads) is closed.
_MAX_REPLY_BACKLOG_BYTES = 1024 * 1024
#: Parsing one connection may do before the others (and the clock) get a turn.
_SLICE_NS = 300_000
#: select() takes descriptors below FD_SETSIZE (1024); keep a margin for the rig's own files.
_MAX_FD = 1000
_ACCEPTS_PER_EVENT = 8
#: How long a listener rests when the process is out of descriptors or memory.
_ACCEPT_PAUSE_NS = 100_000_000
_RESOURCE_ERRNOS = frozenset({errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM})
#: Warnings logged per connection (and refusals per listener) before the rest are counted only.
_WARNINGS_SHOWN = 5


def _peer_of(sock: socket.socket) -> Any:
    try:
        return sock.getpeername()
    except OSError:  # ENOTCONN: the client reset the connection before it was served
        return ("?", 0)


class Connection:
    """One accepted client socket; subclasses implement `consume` (parsing `inbox`)."""

    def __init__(self, sock: socket.socket, reactor: Reactor) -> None:
        self.sock = sock
        self.reactor = reactor
        self.peer = _peer_of(sock)
        self.closed = False
        #: Received bytes not parsed yet (complete items first, then at most a partial one).
        self.inbox = bytearray()
        self._backlog = bytearray()
        self.dropped_packets = 0
        self.on_closed: Callable[[Connection], None] | None = None
        self.parsing = False  # complete items are waiting in the inbox: not read from meanwhile
        self.events = 0  # selector events registered (0: not registered)
        self._warnings = 0

    # -- for subclasses -------------------------------------------------------------------

    def consume(self, until_ns: int) -> bool:
        """Parse complete items at the front of `inbox`, deleting them, until none is left or
        the monotonic clock passes `until_ns`; True when complete items may remain.

        An item over the protocol's bound closes the connection. The default ignores input.
        """
        del until_ns
        self.inbox.clear()
        return False

    def on_close(self) -> None:
        """Called once when the connection closes (either side)."""

    def warn(self, message: str, *args: object) -> None:
        """A warning about this client; after a few, the rest are not logged (a hostile client
        could otherwise flood stderr)."""
        self._warnings += 1
        if self._warnings <= _WARNINGS_SHOWN:
            logging.getLogger(type(self).__module__).warning("%s: " + message, self.peer, *args)
        elif self._warnings == _WARNINGS_SHOWN + 1:
            logging.getLogger(type(self).__module__).warning(
                "%s: further warnings about this client are not logged", self.peer
            )

    # -- output ---------------------------------------------------------------------------

    @property
    def has_output(self) -> bool:
        return bool(self._backlog)

    @property
    def queued_bytes(self) -> int:
        """Input and output bytes this connection holds."""
        return len(self.inbox) + len(self._backlog)

    def send(self, data: bytes, *, droppable: bool = False) -> None:
        """Queue bytes; a droppable packet is discarded while the backlog is over its bound."""
        if self.closed:
            return
        if droppable and len(self._backlog) > _MAX_BACKLOG_BYTES:
            self.dropped_packets += 1
            return
        if len(self._backlog) + len(data) > _MAX_REPLY_BACKLOG_BYTES:
            self.warn("%d bytes of replies not read, closing", len(self._backlog))
            self.close()
            return
        if not self._backlog:
            try:
                sent = self.sock.send(data)
            except (BlockingIOError, InterruptedError):
                sent = 0
            except OSError:
                self.close()
                return
            if sent == len(data):
                return
            data = data[sent:]
        self._backlog += data
        self.reactor.update(self)

    def flush(self) -> None:
        try:
            sent = self.sock.send(self._backlog)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self.close()
            return
        del self._backlog[:sent]
        if not self._backlog:
            self.reactor.update(self)

    # -- input ----------------------------------------------------------------------------

    def read(self) -> None:
        try:
            data = self.sock.recv(_RECV_BYTES)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # ECONNRESET and friends: the client is gone
            data = b""
        if not data:
            self.close()
            return
        self.inbox += data
        self.reactor.schedule(self)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.reactor.forget(self)
        with contextlib.suppress(OSError):
            self.sock.close()
        # Free the buffers now: the connection object may outlive its socket for a while.
        self.inbox = bytearray()
        self._backlog = bytearray()
        if self.on_closed is not None:
            self.on_closed(self)
        self.on_close()


class LineConnection(Connection):
    """A line protocol: `on_line` per complete line; a line over `max_line_bytes` closes."""

    max_line_bytes = 4096

    def on_line(self, line: bytes) -> None:
        raise NotImplementedError

    def consume(self, until_ns: int) -> bool:
        inbox = self.inbox
        while True:
            # Search no further than one line's bound: the work per call stays bounded.
            end = inbox.find(b"\n", 0, self.max_line_bytes + 1)
            if end < 0:
                if len(inbox) > self.max_line_bytes:
                    self.warn("line longer than %d bytes, closing", self.max_line_bytes)
                    self.close()
                return False
            line = bytes(inbox[:end])
            del inbox[: end + 1]
            self.on_line(line)
            if self.closed:
                return False
            if time.monotonic_ns() >= until_ns:
                return bool(inbox)


ConnectionFactory = Callable[[socket.socket, "Reactor"], Connection]


class Listener:
    """A listening loopback socket that turns accepted clients into connections."""

    def __init__(
        self, host: str, port: int, factory: ConnectionFactory, name: str, *, max_connections: int = 64
    ) -> None:
        self.name = name
        self.factory = factory
        self.max_connections = max_connections
        self.refused = 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        # SO_REUSEADDR lets a new rig reuse an address whose old connections linger in
        # TIME_WAIT; on Linux it still refuses a port another socket is listening on.
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((host, port))
        self.sock.listen(64)
        self.sock.setblocking(False)
        self.connections: list[Connection] = []

    def accept(self, reactor: Reactor) -> None:
        for _ in range(_ACCEPTS_PER_EVENT):
            try:
                sock, _addr = self.sock.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                if exc.errno in _RESOURCE_ERRNOS:
                    _log.warning("%s: cannot accept (%s); pausing the listener", self.name, exc)
                    reactor.pause(self, _ACCEPT_PAUSE_NS)
                    return
                # ECONNABORTED, EPROTO, ...: that client gave up; the listener goes on.
                _log.debug("%s: accept failed: %s", self.name, exc)
                continue
            self._adopt(sock, reactor)

    def _adopt(self, sock: socket.socket, reactor: Reactor) -> None:
        if sock.fileno() >= _MAX_FD or len(self.connections) >= self.max_connections:
            self.refused += 1
            if self.refused <= _WARNINGS_SHOWN or self.refused % 1000 == 0:
                _log.warning(
                    "%s: %d connections open, refusing another (%d refused so far)",
                    self.name, len(self.connections), self.refused,
                )  # fmt: skip
            sock.close()
            return
        try:
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError as exc:  # reset before we got to it
            _log.debug("%s: client gone before it was served: %s", self.name, exc)
            sock.close()
            return
        conn = self.factory(sock, reactor)
        if conn.closed:  # e.g. its welcome line could not be sent
            return
        conn.on_closed = self._forget
        self.connections.append(conn)
        reactor.update(conn)
        _log.debug("%s: accepted %s", self.name, conn.peer)

    def _forget(self, conn: Connection) -> None:
        with contextlib.suppress(ValueError):
            self.connections.remove(conn)

    def live(self) -> list[Connection]:
        return list(self.connections)

    def queued_bytes(self) -> int:
        return sum(c.queued_bytes for c in self.connections)

    def close(self) -> None:
        for conn in list(self.connections):
            conn.close()
        with contextlib.suppress(OSError):
            self.sock.close()


class Reactor:
    """Dispatches readable/writable events and parses input in bounded slices."""

    def __init__(self) -> None:
        self._selector = selectors.SelectSelector()
        self.listeners: list[Listener] = []
        self._parsing: deque[Connection] = deque()
        self._paused: list[tuple[int, Listener]] = []
        self.internal_errors = 0
        #: The most CPU time one serving step (an accept batch, a read, a flush, a parse
        #: slice) took: the most a client delays a cycle, whatever the machine's load.
        self.step_peak_ns = 0

    def listen(
        self, host: str, port: int, factory: ConnectionFactory, name: str, *, max_connections: int = 64
    ) -> Listener:
        listener = Listener(host, port, factory, name, max_connections=max_connections)
        self.listeners.append(listener)
        self._selector.register(listener.sock, selectors.EVENT_READ, listener)
        return listener

    # -- interest -------------------------------------------------------------------------

    def update(self, conn: Connection) -> None:
        """Register the events `conn` wants now: read unless it is parsing, write if it has
        output queued."""
        if conn.closed:
            return
        want = (0 if conn.parsing else selectors.EVENT_READ) | (
            selectors.EVENT_WRITE if conn.has_output else 0
        )
        if want == conn.events:
            return
        if conn.events == 0:
            self._selector.register(conn.sock, want, conn)
        elif want == 0:
            self._selector.unregister(conn.sock)
        else:
            self._selector.modify(conn.sock, want, conn)
        conn.events = want

    def schedule(self, conn: Connection) -> None:
        """`conn` has new input: parse it in the coming slices, read nothing more until then."""
        if not conn.parsing:
            conn.parsing = True
            self._parsing.append(conn)
            self.update(conn)

    def forget(self, conn: Connection) -> None:
        if conn.events:
            with contextlib.suppress(KeyError, ValueError):
                self._selector.unregister(conn.sock)
            conn.events = 0

    def pause(self, listener: Listener, duration_ns: int) -> None:
        with contextlib.suppress(KeyError, ValueError):
            self._selector.unregister(listener.sock)
        self._paused.append((time.monotonic_ns() + duration_ns, listener))

    def _resume_listeners(self, now_ns: int) -> None:
        due = [item for item in self._paused if item[0] <= now_ns]
        for item in due:
            self._paused.remove(item)
            self._selector.register(item[1].sock, selectors.EVENT_READ, item[1])

    # -- serving --------------------------------------------------------------------------

    def serve_until(self, deadline_ns: int, *, parse_budget_ns: int | None = None) -> None:
        """Serve socket events until the monotonic deadline (returns at or just after it),
        parsing input for at most `parse_budget_ns` of CPU time (None: no bound).

        With the budget spent the reactor sleeps in select until the deadline: a flood then
        costs the rig part of each cycle, not the whole CPU (a process that never sleeps is
        the scheduler's last pick on a loaded machine), and TCP slows the sender down.
        """
        budget_ns = 2**62 if parse_budget_ns is None else parse_budget_ns
        first = True
        while True:
            now = time.monotonic_ns()
            if self._paused:
                self._resume_listeners(now)
            # A deadline already past still gets one pass over the ready sockets (one parse
            # slice each): a real controller reads its inputs every cycle, and a starved
            # emulator stepping without reading would see clients fall silent that did send
            # (the RTDE watchdog would trip on them).
            late = now >= deadline_ns
            if late and not first:
                return
            first = False
            parse = bool(self._parsing) and budget_ns > 0
            timeout_s = 0.0 if parse or late else (deadline_ns - now) / 1e9
            for key, events in self._selector.select(timeout_s):
                self._dispatch(key.data, events)
            if self._parsing and budget_ns > 0:
                until_ns = now + len(self._parsing) * _SLICE_NS if late else deadline_ns
                budget_ns = self._parse(until_ns, budget_ns)

    def _dispatch(self, target: Listener | Connection, events: int) -> None:
        started = time.thread_time_ns()
        if isinstance(target, Listener):
            try:
                target.accept(self)
            except Exception:  # a bug in a connection's set-up: log it, keep listening
                self.internal_errors += 1
                _log.exception("%s: error accepting a client", target.name)
        else:
            if events & selectors.EVENT_WRITE:
                self.guard(target, target.flush)
            if events & selectors.EVENT_READ and not target.closed:
                self.guard(target, target.read)
        self.step_peak_ns = max(self.step_peak_ns, time.thread_time_ns() - started)

    def _parse(self, deadline_ns: int, budget_ns: int) -> int:
        """One round robin pass: each connection parses for one slice, then goes to the back.
        The budget is CPU time (a slice preempted by another process costs it nothing); what
        is left of it is returned."""
        for _ in range(len(self._parsing)):
            now = time.monotonic_ns()
            if now >= deadline_ns or budget_ns <= 0:
                break
            conn = self._parsing.popleft()
            if conn.closed:
                continue
            started = time.thread_time_ns()
            until_ns = min(deadline_ns, now + min(_SLICE_NS, budget_ns))
            more = self.guard(conn, conn.consume, until_ns)
            spent = time.thread_time_ns() - started
            budget_ns -= spent
            self.step_peak_ns = max(self.step_peak_ns, spent)
            if more and not conn.closed:
                self._parsing.append(conn)
            else:
                conn.parsing = False
                self.update(conn)
        return budget_ns

    def guard(self, conn: Connection, action: Callable[..., Any], *args: Any) -> Any:
        """Run one connection's action; an error escaping it closes that connection only."""
        try:
            return action(*args)
        except Exception:
            self.internal_errors += 1
            _log.exception("%s: internal error serving this client, closing it", conn.peer)
            conn.close()
            return None

    def close(self) -> None:
        for listener in self.listeners:
            listener.close()
        self._selector.close()
