"""Packaging: every imported distribution is declared, and the lock pins exactly what is installed."""

from __future__ import annotations

import ast
import sys
import tomllib
from importlib.metadata import packages_distributions, version
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PACKAGES: list[str] = PYPROJECT["tool"]["setuptools"]["packages"]
#: Extension modules whose distribution's metadata does not name them (ur-rtde ships bare .so files).
#: The extras `make` installs (the Makefile's pip install line).
EXTRAS = ("test", "lint", "train", "cloud", "cluster")
OWNERS = {"rtde_receive": ["ur-rtde"], "rtde_control": ["ur-rtde"], "rtde_io": ["ur-rtde"]}


def _requirements(*extras: str) -> dict[str, Requirement]:
    project = PYPROJECT["project"]
    lines = list(project["dependencies"])
    for extra in extras:
        lines += project["optional-dependencies"][extra]
    return {canonicalize_name(r.name): r for r in map(Requirement, lines)}


def _imported_modules(folder: Path) -> set[str]:
    names: set[str] = set()
    for path in folder.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names


def _undeclared(folders: list[str], declared: dict[str, Requirement]) -> set[str]:
    ours = {*PACKAGES, "tests", "bench"}
    owners = {**packages_distributions(), **OWNERS}
    missing: set[str] = set()
    for module in set().union(*(_imported_modules(ROOT / f) for f in folders)):
        if module in ours or module in sys.stdlib_module_names:
            continue
        dists = {canonicalize_name(d) for d in owners.get(module, [module])}
        if not dists & declared.keys():
            missing.add(f"{module} (from {', '.join(sorted(dists))})")
    return missing


def test_every_package_imported_by_the_library_is_a_dependency() -> None:
    # The `train` extra (JAX, optax) is imported by detectors.train_tcn only, which
    # detectors.train imports only after checking the extra is installed; the `cluster` extra
    # (distributed) by labeller.cluster only, which says how to install it when it is missing.
    assert _undeclared(PACKAGES, _requirements("train", "cluster")) == set()


def test_every_package_imported_by_tests_and_bench_is_declared() -> None:
    assert _undeclared(["tests", "bench"], _requirements(*EXTRAS)) == set()


def _lock() -> dict[str, str]:
    lines = (ROOT / "requirements.lock").read_text(encoding="utf-8").splitlines()
    pins = [line.split("==") for line in lines if line and not line.startswith("#")]
    return {canonicalize_name(name): pinned for name, pinned in pins}


def test_the_lock_pins_every_requirement_within_its_range() -> None:
    lock = _lock()
    for name, requirement in _requirements(*EXTRAS).items():
        assert name in lock, f"{name} is not in requirements.lock: run `make lock`"
        assert requirement.specifier.contains(lock[name], prereleases=True), (
            f"requirements.lock pins {name}=={lock[name]}, outside {requirement}: run `make lock`"
        )


def test_the_installed_versions_are_the_locked_ones() -> None:
    drift = {name: (pinned, version(name)) for name, pinned in _lock().items() if version(name) != pinned}
    assert drift == {}, "installed versions differ from requirements.lock (lock, installed)"


def test_make_installs_every_extra_the_tests_declare() -> None:
    makefile = (ROOT / "Makefile").read_text(encoding="utf-8")
    installs = {
        line.split('-e ".[', 1)[1].split("]", 1)[0] for line in makefile.splitlines() if '-e ".[' in line
    }
    assert installs == {",".join(EXTRAS)}  # the install and the lock lines name the same extras
    assert set(EXTRAS) == set(PYPROJECT["project"]["optional-dependencies"])
