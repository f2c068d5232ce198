"""Output directories are created like `mkdir -p`; a file in the way is one clear error (issue 15's
"a new user's first command fails")."""

from __future__ import annotations

from pathlib import Path

import pytest

from maneuvers.plan import EXAMPLE_PLANS
from sim.synthetic import SyntheticTrial, write_synthetic_trial
from tests.cli import assert_clean_error, slipkit


@pytest.fixture(scope="module")
def trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_trial(
        tmp_path_factory.mktemp("t") / "trial.mcap", SyntheticTrial(duration_s=2.0, raw_streams=True)
    )


def test_the_readmes_first_record_works_in_an_empty_directory(tmp_path: Path) -> None:
    result = slipkit("record", "trials/", "--sim", "--duration", "1", cwd=tmp_path, timeout=180)
    assert result.code == 0, result.err
    assert len(list((tmp_path / "trials").glob("*.mcap"))) == 1


def test_export_bag_and_view_create_their_directories(tmp_path: Path, trial: Path) -> None:
    result = slipkit("export-bag", str(trial), "-o", str(tmp_path / "bags" / "today"))
    assert result.code == 0, result.err
    assert (tmp_path / "bags" / "today" / "trial" / "metadata.yaml").is_file()
    result = slipkit("view", str(trial), "--save", str(tmp_path / "views"))
    assert result.code == 0, result.err
    assert (tmp_path / "views" / "trial.rrd").is_file()


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("export-bag", "{t}", "-o", "{f}"), "--out-dir {f}: is a file, not a directory"),
        (("view", "{t}", "--save", "{t}"), "--save {t}: is a file, not a directory"),
        (("run", str(EXAMPLE_PLANS / "demo_campaign.toml"), "--sim", "--out", "{f}"), "--out {f}: is a file"),
        (
            ("run", str(EXAMPLE_PLANS / "demo_campaign.toml"), "--dry-run", "--out", "{f}"),
            "--out {f}: is a file",
        ),
        (("record", "{f}/below", "--sim"), "cannot create the directory"),
        (("view", "{t}", "--serve-web", "--port", "0"), "--port must be a TCP port 1..65535, got 0"),
    ],
    ids=[
        "export-bag-onto-file",
        "view-save-onto-trial",
        "run-out-file",
        "dry-run-out-file",
        "record-below-a-file",
        "view-port-0",
    ],
)
def test_a_file_in_the_way_is_one_clear_error(
    tmp_path: Path, trial: Path, args: tuple[str, ...], match: str
) -> None:
    a_file = tmp_path / "afile"
    a_file.write_text("not a directory")
    values = {"t": str(trial), "f": str(a_file)}
    result = slipkit(*(a.format(**values) for a in args))
    assert_clean_error(result, match.format(**values))
    assert a_file.read_text() == "not a directory"
