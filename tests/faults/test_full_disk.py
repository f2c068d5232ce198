"""A full disk mid-trial: a clean one-line error, and the trial valid (recoverable) up to the failure."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

from schemas.reader import TrialReader
from schemas.recover import recover

ROOT = Path(__file__).resolve().parents[2]

# The file-size limit makes the kernel refuse writes past 256 KiB with EFBIG, exactly where a full
# disk would refuse them with ENOSPC: the writer must turn either into a TrialError.
WRITER = textwrap.dedent(
    """
    import resource, signal, sys
    from pathlib import Path
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (256 * 1024, 256 * 1024))
    from schemas.errors import TrialError
    from schemas.metadata import TrialInfo
    from schemas.writer import TrialWriter, WriterConfig
    from tests.schemas.conftest import sample_messages
    path = Path(sys.argv[1])
    clock = [0]
    try:
        with TrialWriter(path, trial=TrialInfo(trial_id="full"), config=WriterConfig(compression="none"),
                         monotonic_ns=lambda: clock[0]) as writer:
            for i in range(100_000):
                clock[0] = i * 10_000_000
                for topic, message in sample_messages(writer, i).items():
                    writer.write(topic, message, clock[0])
    except TrialError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(1)
    """
)


def test_full_disk_gives_a_clean_error_and_a_recoverable_trial(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    proc = subprocess.run(
        [sys.executable, "-c", WRITER, str(path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.startswith("error: writing ") and "recoverable" in proc.stderr
    partial = tmp_path / "full.mcap.partial"
    assert partial.exists() and not path.exists()
    report = recover(partial)
    assert report.messages > 100
    with TrialReader(report.output) as reader:
        seqs = reader.frame("/sync/sample")["seq"].to_list()
    assert seqs == list(range(len(seqs)))
