"""Benchmark: the collection at scale — catalogue, export on a Dask cluster, trials in object storage.

Three measurements in one run, each against a baseline of the same run:

1. Catalogue (`slipkit catalog`): N trial files (default 1 000 short trials: 20 distinct ones,
   each copied under new names), first build and an incremental build after 10 new files.
2. Export of H hours of distinct 5-minute trials (default 10 h = 120 trials) in one process and
   with `--cluster local:2`: wall time of each command (start-up and the cluster's start
   included), and whether the two datasets are byte-identical.
3. The same export read from `s3://` on a loopback S3 server (moto's, bench.s3server) with an
   empty download cache, against the local export: the throughput ratio. moto is a Python
   server, so this measures the client path and the cache, not a real store's bandwidth.

    python -m bench.scale [--catalog-trials 1000] [--hours 10] [--repeats 1]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench._report import report
from bench.export import campaign_spec
from bench.s3server import s3_server
from labeller.catalog import build_catalog, write_catalog
from sim.synthetic_phases import write_trial

ROOT = Path(__file__).resolve().parent.parent
DISTINCT_CATALOG_TRIALS = 20


def slipkit(*args: str, env: dict[str, str] | None = None) -> float:
    """Wall time of one `slipkit` command (fails the benchmark if the command fails)."""
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "slipkit", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, **(env or {})},
        check=False,
    )
    if proc.returncode != 0:
        raise SystemExit(f"slipkit {' '.join(args)} failed:\n{proc.stderr[-2000:]}")
    return time.perf_counter() - start


def tree_digest(root: Path) -> str:
    digest = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            digest.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes())
    return digest.hexdigest()


def catalog_figures(root: Path, n_trials: int) -> dict[str, float | int | str]:
    source = root / "distinct"
    source.mkdir()
    distinct = [write_trial(source, campaign_spec(k, 0.5)) for k in range(DISTINCT_CATALOG_TRIALS)]
    collection = root / "collection"
    for k in range(n_trials + 10):
        folder = collection / f"day_{k // 100:03d}"
        folder.mkdir(parents=True, exist_ok=True)
        target = folder / f"trial_{k:05d}.mcap"
        shutil.copyfile(distinct[k % len(distinct)], target)
        if k >= n_trials:
            os.rename(target, folder / f".new_{k:05d}")  # hidden until the incremental run
    total_mb = sum(p.stat().st_size for p in collection.rglob("*.mcap")) / 1e6
    start = time.perf_counter()
    first = build_catalog([collection])
    first_s = time.perf_counter() - start
    write_catalog(first.frame, root / "catalog.parquet")
    for hidden in collection.rglob(".new_*"):
        hidden.rename(hidden.with_name(f"trial_{hidden.name.removeprefix('.new_')}.mcap"))
    start = time.perf_counter()
    again = build_catalog([collection], first.frame)
    incremental_s = time.perf_counter() - start
    assert again.read == 10 and again.reused == n_trials, (again.read, again.reused)
    per_1000 = 1000 / n_trials
    return {
        "catalogue: trials": n_trials,
        "catalogue: MB of trials": round(total_mb, 1),
        "catalogue: first build per 1000 trials s": first_s * per_1000,
        "catalogue: incremental (+10 trials) s": incremental_s,
        "catalogue: file MB": (root / "catalog.parquet").stat().st_size / 1e6,
        "catalogue: columns": first.frame.width,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--catalog-trials", type=int, default=1000)
    parser.add_argument("--hours", type=float, default=10.0)
    parser.add_argument("--trial-minutes", type=float, default=5.0)
    parser.add_argument("--repeats", type=int, default=1, help="exports per mode (medians are quoted)")
    args = parser.parse_args()
    n_trials = max(2, round(args.hours * 60 / args.trial_minutes))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        figures = catalog_figures(root, args.catalog_trials)
        trials = root / "trials"
        trials.mkdir()
        start = time.perf_counter()
        files = [write_trial(trials, campaign_spec(k, args.trial_minutes)) for k in range(n_trials)]
        generate_s = time.perf_counter() - start
        trial_mb = sum(p.stat().st_size for p in files) / 1e6
        single: list[float] = []
        cluster: list[float] = []
        remote: list[float] = []
        digests: dict[str, set[str]] = {"single": set(), "cluster": set(), "s3": set()}
        with s3_server() as server:
            env = server.environment()
            import fsspec  # after the environment is known: s3fs reads it when the store is opened

            os.environ.update(env)
            fs = fsspec.filesystem("s3", skip_instance_cache=True)
            fs.mkdir("bench-trials")
            start = time.perf_counter()
            fs.put(str(trials) + "/", "bench-trials/campaign/", recursive=True)
            upload_s = time.perf_counter() - start
            for r in range(args.repeats):
                for name, times, extra, source, cache in (
                    ("single", single, (), str(trials), None),
                    ("cluster", cluster, ("--cluster", "local:2"), str(trials), None),
                    ("s3", remote, (), "s3://bench-trials/campaign", root / f"cache_{r}"),
                ):
                    out = root / f"out_{name}_{r}"
                    run_env = {**env, "SLIPKIT_CACHE": str(cache)} if cache else env
                    times.append(slipkit("export", source, "-o", str(out), *extra, env=run_env))
                    digests[name].add(tree_digest(out))
                    shutil.rmtree(out)
        single_s, cluster_s, s3_s = (statistics.median(t) for t in (single, cluster, remote))
        identical = len(digests["single"] | digests["cluster"] | digests["s3"]) == 1
    hours = n_trials * args.trial_minutes / 60
    figures |= {
        "export: trials": n_trials,
        "export: hours of data": round(hours, 2),
        "export: MB of trials": round(trial_mb, 1),
        "export: generate trials s": generate_s,
        f"export {hours:g} h, one process s (median)": single_s,
        f"export {hours:g} h, --cluster local:2 s (median)": cluster_s,
        "cluster overhead vs one process %": 100 * (cluster_s / single_s - 1),
        "cluster and s3 datasets byte-identical to one process": str(identical),
        "s3: upload to the loopback server MB/s": trial_mb / upload_s,
        f"export {hours:g} h from s3:// (empty cache) s (median)": s3_s,
        "s3: throughput ratio s3 / local disk": single_s / s3_s,
    }
    report(
        "scale",
        figures,
        ratio=("one process / --cluster local:2", single_s / cluster_s),
        targets={
            "cluster overhead vs one process %": "<= 20",
            "cluster and s3 datasets byte-identical to one process": "True",
        },
    )


if __name__ == "__main__":
    main()
