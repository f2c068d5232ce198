"""A real S3 API on loopback for the s3:// tests and bench.scale: moto's standalone server in a child process.

`python -m bench.s3server HOST` prints the port it listens on, serves until its stdin closes (the
test process ended, however it ended) and exits: it never outlives the tests. With
INITIAL_NO_AUTH_ACTION_COUNT=0 in its environment moto checks credentials, so unknown keys get
403 (the unauthorised-bucket test).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class S3Server:
    endpoint: str

    def environment(self) -> dict[str, str]:
        """What a client (s3fs through botocore) needs to use this server, and nothing on the network."""
        return {
            "AWS_ENDPOINT_URL": self.endpoint,
            "AWS_ACCESS_KEY_ID": "testing",
            "AWS_SECRET_ACCESS_KEY": "testing",
            "AWS_DEFAULT_REGION": "us-east-1",
            "AWS_EC2_METADATA_DISABLED": "true",
            "AWS_CONFIG_FILE": os.devnull,
            "AWS_SHARED_CREDENTIALS_FILE": os.devnull,
        }


@contextmanager
def s3_server(host: str = "127.0.0.1", *, check_auth: bool = False) -> Iterator[S3Server]:
    """Start the server in a child process; stop it on exit."""
    env = dict(os.environ)
    if check_auth:
        env["INITIAL_NO_AUTH_ACTION_COUNT"] = "0"
    proc = subprocess.Popen(
        [sys.executable, "-m", "bench.s3server", host],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,  # werkzeug's request log
        text=True,
        env=env,
        cwd=Path(__file__).resolve().parents[1],  # `bench` importable wherever the caller runs
    )
    try:
        assert proc.stdout is not None
        port = proc.stdout.readline().strip()
        if not port.isdigit():
            raise RuntimeError(f"the S3 server did not start (printed {port!r})")
        yield S3Server(f"http://{host}:{port}")
    finally:
        if proc.stdin is not None:
            proc.stdin.close()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def main() -> None:
    from moto.server import ThreadedMotoServer

    server = ThreadedMotoServer(
        ip_address=sys.argv[1] if len(sys.argv) > 1 else "127.0.0.1", port=0, verbose=False
    )
    server.start()
    print(server.get_host_and_port()[1], flush=True)
    sys.stdin.read()  # returns at EOF: the test process closed it, or ended
    server.stop()


if __name__ == "__main__":
    main()
