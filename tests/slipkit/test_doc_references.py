"""Every document the code, the docs and the README cite is in the repository."""

from __future__ import annotations

import re
import subprocess

from tests.cli import ROOT

#: `docs/hardware.md`, `hardware.md §2`, `trial-format.md`: a Markdown file named in text.
CITED = re.compile(r"(?<![\w/.-])((?:[\w-]+/)*[\w-]+\.md)\b")
SECTION = re.compile(r"hardware\.md §(\d+)")
#: Markdown files slipkit writes (not documents of the repository): the evaluation's report.
WRITTEN = {"report.md"}


def _tracked(*suffixes: str) -> list[str]:
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [f for f in files.split() if f.endswith(suffixes)]


def test_every_cited_document_exists() -> None:
    missing: set[str] = set()
    for name in _tracked(".py", ".md", ".toml"):
        path = ROOT / name
        for cited in CITED.findall(path.read_text(encoding="utf-8")):
            if cited.rsplit("/", 1)[-1] in WRITTEN:
                continue
            candidates = (ROOT / cited, ROOT / "docs" / cited, path.parent / cited)
            if not any(c.is_file() for c in candidates):
                missing.add(f"{name}: {cited}")
    assert missing == set()


def test_every_cited_hardware_section_exists() -> None:
    sections = {
        int(n) for n in re.findall(r"^## §(\d+) ", (ROOT / "docs/hardware.md").read_text("utf-8"), re.M)
    }
    cited = {
        (name, int(n))
        for name in _tracked(".py", ".md")
        for n in SECTION.findall((ROOT / name).read_text(encoding="utf-8"))
    }
    assert {c for c in cited if c[1] not in sections} == set()
    assert len(cited) > 20  # the code does cite it
