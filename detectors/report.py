"""An evaluation written out: report.md (the thesis's table shapes), report.json, output.png.

The JSON holds the same numbers as the Markdown; the PNG is a Figure 5.1-style plot of the true
label, the detector's probability and its registered slip over one trial.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from detectors.errors import EvaluationError
from detectors.evaluate import Evaluation, Trace
from detectors.metrics import THRESHOLD

REPORT_MD = "report.md"
REPORT_JSON = "report.json"
OUTPUT_PNG = "output.png"


def _pct(value: float) -> str:
    return f"{100 * value:.1f}"


def _ms(value: float) -> str:
    return "–" if math.isnan(value) else f"{value:.1f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]


def table_5_1_rows(evaluations: Sequence[Evaluation]) -> list[list[str]]:
    """Table 5.1: weighted accuracy, precision, recall, F1 (%) and the slip class's F1, per detector."""
    rows = []
    for e in evaluations:
        s = e.scores
        rows.append(
            [
                e.identity.name,
                _pct(s.accuracy),
                _pct(s.weighted_precision),
                _pct(s.weighted_recall),
                _pct(s.weighted_f1),
                _pct(s.f1),
                str(s.confusion.total),
            ]
        )
    return rows


TABLE_5_1_HEADER = ("detector", "accuracy", "precision", "recall", "F1", "F1 (slip)", "windows")


def _source_lines(e: Evaluation) -> list[str]:
    src = e.source
    ident = e.identity
    model = f"`{ident.model_path}` (sha256 `{ident.model_sha256}`)" if ident.model_path else "none"
    details = ", ".join(f"{k} {v}" for k, v in sorted(ident.details.items()))
    lines = [f"- detector: **{ident.name}**; model file: {model}" + (f"; {details}" if details else "")]
    if src["kind"] == "dataset":
        lines.append(
            f"- dataset: `{src['path']}` (card sha256 `{src['dataset_sha256']}`), split {src['split']}, "
            f"{len(src['trials'])} test trial(s)"
        )
    else:
        lines.append(f"- trials: {len(src['trials'])} files, every valid window (no balancing)")
    return lines


def render_markdown(main: Evaluation, baselines: Sequence[Evaluation] = ()) -> str:
    """report.md of an evaluation (and its baselines' Table 5.1 rows)."""
    out = ["# Detector evaluation", "", *_source_lines(main), ""]
    out += ["## Classification (cf. thesis Table 5.1)", "", "Weighted figures in %, on windows.", ""]
    out += _table(TABLE_5_1_HEADER, table_5_1_rows([main, *baselines]))
    out += ["", "## F1 per condition (cf. thesis Table 5.2)", ""]
    out += _table(
        ("slip type", "speed", "direction", "curvature", "slip windows", "static windows", "F1 (slip)", "F1"),
        [
            [*c.key, c.slip_windows, c.static_windows, _pct(c.scores.f1), _pct(c.scores.weighted_f1)]
            for c in main.conditions
        ],
    )
    lat = main.latency
    out += ["", "## Detection latency (cf. thesis Table 5.3)", ""]
    if lat.overall is None:
        out += [f"Latency {lat.skipped}.", ""]
    else:
        out += [f"Measured on {lat.trials} trial(s), {lat.method}.", ""]
        out += _table(
            ("slip type", "speed", "curvature", "transitions", "missed", "mean ms", "median ms", "p90 ms"),
            [
                [*r.key, r.transitions, r.missed, _ms(r.mean_ms), _ms(r.median_ms), _ms(r.p90_ms)]
                for r in lat.rows
            ],
        )
        o = lat.overall
        out += [
            "",
            f"Overall: mean {_ms(o.mean_ms)} ms, median {_ms(o.median_ms)} ms over {o.detected} detected "
            f"transitions; {o.missed} of {o.transitions} missed.",
        ]
    t = main.inference
    out += [
        "",
        "## Inference time",
        "",
        f"- per window, batch of 1: p50 {t.p50_ms:.3f} ms, p99 {t.p99_ms:.3f} ms ({t.calls} calls);",
        f"- amortised over a batch of {t.batch}: {t.batch_ms_per_window:.4f} ms per window.",
        "",
    ]
    if main.trace is not None:
        out += [f"![detector output over trial {main.trace.trial_id}]({OUTPUT_PNG})", ""]
    out += ["## Rules", ""]
    out += [f"- {name}: {text}." for name, text in main.rules.items()]
    return "\n".join(out) + "\n"


def plot_trace(trace: Trace, path: Path, title: str) -> None:
    """Figure 5.1's shape: true label, probability and registered slip over a trial's time."""
    import matplotlib

    matplotlib.use("Agg")  # files only: no display is ever needed
    import matplotlib.pyplot as plt

    origin = int(trace.stamp_ns[0]) if trace.stamp_ns.shape[0] else 0
    t = (trace.stamp_ns - origin) / 1e9
    o = trace.outputs
    to = (o.stamp_ns - origin) / 1e9
    fig, ax = plt.subplots(figsize=(10, 3.2), dpi=100)
    try:
        ax.fill_between(t, 0, np.nan_to_num(trace.label), step="post", color="0.85", label="true slip")
        ax.plot(to, o.probability, color="tab:blue", lw=0.9, label="probability")
        ax.plot(to, np.where(o.slip, 1.04, np.nan), color="tab:red", lw=3, label="registered slip")
        ax.axhline(THRESHOLD, color="0.5", lw=0.6, ls="--")
        ax.set_ylim(-0.05, 1.1)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("slip")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="lower right", fontsize=8, ncols=3, framealpha=0.9)
        fig.tight_layout()
        fig.savefig(path, format="png")
    finally:
        plt.close(fig)


def write_report(out: Path, main: Evaluation, baselines: Sequence[Evaluation] = ()) -> list[Path]:
    """Write REPORT/ (a new or existing directory); the files written."""
    if out.exists() and not out.is_dir():
        raise EvaluationError(f"{out} exists and is not a directory; choose another report directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = [out / REPORT_MD, out / REPORT_JSON]
        (out / REPORT_MD).write_text(render_markdown(main, baselines), encoding="utf-8")
        payload = main.to_dict() | {"baselines": [b.to_dict() for b in baselines]}
        (out / REPORT_JSON).write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n", encoding="utf-8")
        if main.trace is not None:
            title = f"{main.identity.name} on trial {main.trace.trial_id}"
            plot_trace(main.trace, out / OUTPUT_PNG, title)
            written.append(out / OUTPUT_PNG)
    except OSError as exc:
        raise EvaluationError(f"{out}: cannot write the report: {exc.strerror or exc}") from exc
    return written
