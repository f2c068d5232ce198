"""Every command that writes files meets a full disk with one `error: …` line, never a bug report.

The file-size limit (RLIMIT_FSIZE) makes the kernel refuse writes past a few KiB with EFBIG, where
a full disk would refuse them with ENOSPC; the CLI treats both alike. The trial read stays intact.
"""

from __future__ import annotations

import hashlib
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from sim.synthetic import SyntheticTrial, write_synthetic_trial

ROOT = Path(__file__).resolve().parents[2]
LIMIT_BYTES = 16 * 1024

RUN_CLI = textwrap.dedent(
    f"""
    import resource, signal, sys
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, ({LIMIT_BYTES}, {LIMIT_BYTES}))
    from slipkit.cli import main
    sys.argv = ["slipkit", *sys.argv[1:]]
    main()
    """
)


@pytest.fixture(scope="module")
def trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_trial(tmp_path_factory.mktemp("full") / "t.mcap", SyntheticTrial(duration_s=4.0))


@pytest.mark.parametrize(
    "command",
    [
        ["export", "{trial}", "-o", "{out}/dataset"],
        ["export-bag", "{trial}", "-o", "{out}"],
        ["view", "{trial}", "--save", "{out}"],
        ["import", "{bag}", "-o", "{out}"],
    ],
    ids=["export", "export-bag", "view-save", "import"],
)
def test_a_full_disk_is_one_error_line(command: list[str], trial: Path, tmp_path: Path) -> None:
    before = hashlib.sha256(trial.read_bytes()).hexdigest()
    out = tmp_path / "out"
    bag = tmp_path / "bag"
    if "{bag}" in command:  # a bag to import: exported without the limit
        subprocess.run(
            [sys.executable, "-m", "slipkit", "export-bag", str(trial), "-o", str(bag)],
            check=True,
            capture_output=True,
            cwd=ROOT,
            timeout=120,
        )
        bag = next(bag.iterdir())
    args = [a.format(trial=trial, out=out, bag=bag) for a in command]
    proc = subprocess.run(
        [sys.executable, "-c", RUN_CLI, *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=180,
        check=False,
    )
    lines = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(lines) == 1 and "internal error" not in lines[0], proc.stderr
    assert hashlib.sha256(trial.read_bytes()).hexdigest() == before
