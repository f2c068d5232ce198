"""A TCP proxy on loopback that cuts the traffic to a server part-way: the network failing under a
real client (s3fs and botocore here), with no client code patched.

`cutting_proxy(target, cut_after=N)` forwards connections to `target` until the clients have sent
N bytes in all; the connection carrying byte N is then reset (RST, as a dropped link or a dying
load balancer does). With ``stay_down=True`` every later connection is reset too (the store is
gone); otherwise traffic passes again (a blip that a retry gets over). Threads are daemons and the
proxy closes when its block ends, so it never outlives the test.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field

_CHUNK = 16 * 1024


def _reset(sock: socket.socket) -> None:
    """Close with an RST rather than a FIN: the peer sees the connection reset, mid-request."""
    with contextlib.suppress(OSError):
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    with contextlib.suppress(OSError):
        sock.close()


@dataclass
class CuttingProxy:
    target: tuple[str, int]
    cut_after: int
    stay_down: bool
    address: tuple[str, int] = ("127.0.0.1", 0)
    sent: int = 0  # bytes the clients sent through the proxy
    cuts: int = 0  # connections reset
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _down: bool = False
    _cut_done: bool = False

    @property
    def endpoint(self) -> str:
        return f"http://{self.address[0]}:{self.address[1]}"

    def _count(self, n: int) -> bool:
        """Count `n` bytes from a client; True when the connection carrying them must be cut."""
        with self._lock:
            if self._down:
                return True
            self.sent += n
            if not self._cut_done and self.sent >= self.cut_after:
                self._cut_done = True
                self._down = self.stay_down
                return True
            return False

    def _serve(self, client: socket.socket) -> None:
        with self._lock:
            refuse = self._down
        if refuse:
            self.cuts += 1
            _reset(client)
            return
        try:
            server = socket.create_connection(self.target, timeout=10)
        except OSError:
            _reset(client)
            return
        done = threading.Event()

        def upstream() -> None:  # client → server, counted and cut
            try:
                while not done.is_set():
                    data = client.recv(_CHUNK)
                    if not data:
                        break
                    if self._count(len(data)):
                        with self._lock:
                            self.cuts += 1
                        break
                    server.sendall(data)
            except OSError:
                pass
            finally:
                done.set()
                _reset(client)
                _reset(server)

        def downstream() -> None:  # server → client, as it comes
            try:
                while not done.is_set():
                    data = server.recv(_CHUNK)
                    if not data:
                        break
                    client.sendall(data)
            except OSError:
                pass
            finally:
                done.set()
                with contextlib.suppress(OSError):
                    client.shutdown(socket.SHUT_WR)

        threading.Thread(target=downstream, daemon=True).start()
        upstream()


@contextlib.contextmanager
def cutting_proxy(target: tuple[str, int], *, cut_after: int, stay_down: bool) -> Iterator[CuttingProxy]:
    """A proxy to `target` on a free loopback port that cuts the traffic after `cut_after` bytes."""
    listener = socket.create_server(("127.0.0.1", 0))
    listener.settimeout(0.2)
    proxy = CuttingProxy(target, cut_after, stay_down, listener.getsockname()[:2])
    stop = threading.Event()

    def accept() -> None:
        while not stop.is_set():
            try:
                client, _ = listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            client.settimeout(30)
            threading.Thread(target=proxy._serve, args=(client,), daemon=True).start()

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    try:
        yield proxy
    finally:
        stop.set()
        listener.close()
        thread.join(timeout=5)
