"""The dataset card: card.json (machine-readable) and README.md (the same facts for people).

Nothing in it depends on when or where the export ran: no timestamps, file names not paths.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from labeller.annotate import CURVATURES
from labeller.config import SPLITS, ExportConfig
from labeller.contact import RULES, ContactBasis
from labeller.label import SLIP_TYPES
from labeller.rates import RATE_TOLERANCE
from labeller.validity import INVALID_FIELDS, describe
from schemas.version import slipkit_version

CARD_FORMAT = "slipkit-dataset"
#: 2: frame rate, window duration and invalid samples; status "non_finite" first. 3: how contact is
#: decided, per trial and flagged disagreements; .mat files of a single window dropped (issue 14).
CARD_VERSION = 3
CLASSES = ("no_slip", "slip")


@dataclass(frozen=True, kw_only=True)
class TrialEntry:
    """One source trial as the card lists it."""

    trial_id: str
    file: str
    sha256: str
    split: str
    conditions: dict[str, Any]
    samples: int
    labelled: int
    slip_samples: int
    windows_valid: tuple[int, int]  # (no slip, slip)
    windows_kept: tuple[int, int]
    frame_rate_hz: float = 0.0  # of the source samples
    invalid: Mapping[str, int] | None = None  # invalid samples per field and "total"
    contact: Mapping[str, Any] | None = None  # labeller.contact.ContactCheck.to_dict()


@dataclass(frozen=True, kw_only=True)
class CardInputs:
    """Everything the card reports."""

    config: ExportConfig
    trials: Sequence[TrialEntry]
    skipped: Sequence[tuple[str, str]]  # (file, reason)
    table: Mapping[tuple[str, str, str, str], int]  # (split, slip_type, speed_bin, curvature) -> kept
    files: Mapping[str, str]  # format -> layout description
    damaged: Sequence[tuple[str, str]] = ()  # (file, damaged chunk whose messages were left out)
    mat_dropped: Sequence[tuple[str, str]] = ()  # (trial id, why its data.mat was not written)
    marked_bad: Sequence[tuple[str, str]] = ()  # (file, review note): left out, marked bad


def _split_stats(trials: Sequence[TrialEntry]) -> dict[str, Any]:
    stats: dict[str, Any] = {}
    total_windows = sum(sum(t.windows_kept) for t in trials)
    for split in SPLITS:
        members = [t for t in trials if t.split == split]
        kept = [sum(t.windows_kept[c] for t in members) for c in range(2)]
        valid = [sum(t.windows_valid[c] for t in members) for c in range(2)]
        stats[split] = {
            "trials": len(members),
            "samples": sum(t.samples for t in members),
            "windows": dict(zip(CLASSES, kept, strict=True)),
            "windows_before_balance": dict(zip(CLASSES, valid, strict=True)),
            "fraction_of_windows": round(sum(kept) / total_windows, 6) if total_windows else 0.0,
            "fraction_of_trials": round(len(members) / len(trials), 6) if trials else 0.0,
        }
    return stats


def _table(table: Mapping[tuple[str, str, str, str], int], split: str | None) -> list[dict[str, Any]]:
    """Rows (slip_type, speed) x columns curvature of kept windows, like the thesis's Table 4.1."""
    cells: dict[tuple[str, str], dict[str, int]] = {}
    for (s, kind, speed, curvature), count in table.items():
        if split is None or s == split:
            row = cells.setdefault((kind, speed), dict.fromkeys(CURVATURES, 0))
            row[curvature] += count
    order = {k: i for i, k in enumerate(SLIP_TYPES)}
    rows = []
    keys = sorted(cells, key=lambda key: (order[key[0]], _speed_key(key[1])))
    for kind, speed in keys:
        counts = cells[(kind, speed)]
        rows.append({"slip_type": kind, "speed": speed, **counts, "total": sum(counts.values())})
    return rows


def _speed_key(speed: str) -> tuple[int, float, str]:
    for suffix, rank in (("cmps", 0), ("radps", 1)):
        if speed.endswith(suffix):
            try:
                return rank, float(speed.removesuffix(suffix)), speed
            except ValueError:
                break
    return 2, 0.0, speed


def _invalid(trial: TrialEntry) -> dict[str, int]:
    given = trial.invalid or {}
    return {name: int(given.get(name, 0)) for name in (*INVALID_FIELDS, "total")}


def _rates(config: ExportConfig, trials: Sequence[TrialEntry]) -> dict[str, Any]:
    """The frame rate and the invalid samples of the dataset (card keys)."""
    rates = sorted(t.frame_rate_hz for t in trials)
    rate = (
        config.resample_hz if config.resample_hz is not None else (rates[len(rates) // 2] if rates else 0.0)
    )
    invalid = {name: sum(_invalid(t)[name] for t in trials) for name in (*INVALID_FIELDS, "total")}
    return {
        "frame_rate_hz": round(rate, 3),
        "window_s": round(config.window.length / rate, 6) if rate else 0.0,
        "resampled": config.resample_hz is not None,
        "invalid_samples": invalid,
    }


def _contact(trial: TrialEntry) -> dict[str, Any]:
    return dict(trial.contact) if trial.contact is not None else {"rule": "unrecorded", "flagged": False}


def _contact_summary(config: ExportConfig, trials: Sequence[TrialEntry]) -> dict[str, Any]:
    """How contact was decided, per rule, and the trials whose force and barometers disagree."""
    rules = [_contact(t)["rule"] for t in trials]
    return {
        "rules": [
            {"rule": rule, "trials": rules.count(rule), "text": ContactBasis(rule).describe(config.label)}
            for rule in RULES
            if rule in rules
        ],
        "flagged": [
            {"trial_id": t.trial_id, "file": t.file, "reason": _flag_reason(_contact(t), config)}
            for t in trials
            if _contact(t)["flagged"]
        ],
    }


def _flag_reason(contact: Mapping[str, Any], config: ExportConfig) -> str:
    parts = []
    if contact.get("longest_force_only_s"):
        parts.append(f"force without the barometers for {contact['longest_force_only_s']:g} s")
    if contact.get("longest_barometers_only_s"):
        parts.append(f"the barometers without the force for {contact['longest_barometers_only_s']:g} s")
    limit = config.label.contact_disagreement_s
    return f"force and barometers disagree ({', '.join(parts)}; longer than {limit:g} s)"


def build_card(inputs: CardInputs) -> dict[str, Any]:
    """The card.json content."""
    trials = sorted(inputs.trials, key=lambda t: t.trial_id)
    return _rates(inputs.config, trials) | {
        "contact": _contact_summary(inputs.config, trials),
        "mat_dropped": [{"trial_id": t, "reason": r} for t, r in sorted(inputs.mat_dropped)],
        "format": CARD_FORMAT,
        "format_version": CARD_VERSION,
        "slipkit_version": slipkit_version(),
        "config": inputs.config.to_dict(),
        "classes": list(CLASSES),
        "splits": _split_stats(trials),
        "table_4_1": {"all": _table(inputs.table, None)}
        | {split: _table(inputs.table, split) for split in SPLITS},
        "trials": [
            {
                "trial_id": t.trial_id,
                "file": t.file,
                "sha256": t.sha256,
                "split": t.split,
                "samples": t.samples,
                "labelled": t.labelled,
                "slip_samples": t.slip_samples,
                "frame_rate_hz": round(t.frame_rate_hz, 3),
                "invalid_samples": _invalid(t),
                "contact": _contact(t),
                "windows_before_balance": dict(zip(CLASSES, t.windows_valid, strict=True)),
                "windows": dict(zip(CLASSES, t.windows_kept, strict=True)),
                "conditions": t.conditions,
            }
            for t in trials
        ],
        "skipped": [{"file": f, "reason": r} for f, r in sorted(inputs.skipped)],
        "marked_bad": [{"file": f, "note": n} for f, n in sorted(inputs.marked_bad)],
        "damaged_chunks": [{"file": f, "chunk": c} for f, c in sorted(inputs.damaged)],
        "files": dict(sorted(inputs.files.items())),
    }


def card_json(card: Mapping[str, Any]) -> str:
    """Stable JSON text of the card."""
    return json.dumps(card, indent=2, sort_keys=True, ensure_ascii=True) + "\n"


def _md_table(header: Sequence[str], rows: Sequence[Sequence[object]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


def _readme_rates(card: Mapping[str, Any]) -> list[str]:
    rate = card["frame_rate_hz"]
    how = (
        "every trial resampled onto it (linear; slerp for the orientation; nearest for counters and flags)"
        if card["resampled"]
        else f"each trial's median stamp step, the same in every trial (within {RATE_TOLERANCE:.0%})"
    )
    rates = sorted({t["frame_rate_hz"] for t in card["trials"]})
    source = f"; source rates {', '.join(f'{r:g}' for r in rates)} Hz" if card["resampled"] else ""
    invalid = card["invalid_samples"]
    return [
        f"- frame rate {rate:g} Hz, {how}{source}: a window lasts {card['window_s']:g} s;",
        f"- invalid samples (a non-finite pressure, pose, speed or force): {invalid['total']}"
        + (f", {describe(invalid)}" if invalid["total"] else "")
        + "; they are never labelled and no window contains one.",
    ]


def _readme_contact(card: Mapping[str, Any]) -> list[str]:
    contact = card["contact"]
    out = ["", "## Contact", ""]
    out += [f"- {r['trials']} trial(s): {r['text']};" for r in contact["rules"]]
    limit = card["config"]["label"]["contact_disagreement_s"]
    if contact["flagged"]:
        out += ["", f"Flagged: force and barometers disagree for longer than {limit} s:", ""]
        out += [f"- {f['trial_id']} ({f['file']}): {f['reason']}" for f in contact["flagged"]]
    else:
        out += [f"- no trial's force and barometers disagree for longer than {limit} s."]
    return out


def render_readme(card: Mapping[str, Any]) -> str:
    """README.md of the dataset, from its card."""
    cfg = card["config"]
    label, window = cfg["label"], cfg["window"]
    out = [
        "# slipkit slip dataset",
        "",
        f"Exported by slipkit {card['slipkit_version']} (card format {card['format_version']}). "
        "Every figure here is also in `card.json`.",
        "",
        "## Labels",
        "",
        f"- slip if the fingertip's tangential speed > {label['slip_speed_mps']} m/s or "
        f"|omega about the normal| > {label['slip_omega_radps']} rad/s (sensor frame);",
        f"- a sample is labelled only if the robot state is valid, the tangential speed is below "
        f"{label['invalid_speed_mps']} m/s and it is in contact: the normal force is at least "
        f"{label['contact_force_n']} N (never before the trial's force zeroing) and the live barometers' "
        f"mean |zeroed counts| at least {label['barometer_noise_counts']} (below it they read noise); "
        "see Contact;",
        f"- windows of {window['length']} samples labelled by their last sample, never crossing a "
        f"trial boundary, a gap (> {window['gap_factor']} x the frame period, or a frame-counter jump) "
        "or an invalid sample;",
        *_readme_rates(card),
        "",
        f"Balance: `{cfg['balance']}`; split {cfg['split']} grouped by trial, stratified by "
        f"curvature x maneuver; holdout: {', '.join(cfg['holdout']) or 'none'}; seed {cfg['seed']}.",
        "",
        "## Windows per split and class",
        "",
    ]
    rows = []
    for split, s in card["splits"].items():
        w, b = s["windows"], s["windows_before_balance"]
        rows.append(
            [
                split,
                s["trials"],
                w["no_slip"],
                w["slip"],
                b["no_slip"],
                b["slip"],
                s["fraction_of_windows"],
                s["fraction_of_trials"],
            ]
        )
    out += _md_table(
        [
            "split",
            "trials",
            "no slip",
            "slip",
            "no slip (before balance)",
            "slip (before balance)",
            "fraction of windows",
            "fraction of trials",
        ],
        rows,
    )
    out += ["", "## Windows by slip type, speed and curvature (cf. thesis Table 4.1)", ""]
    table = card["table_4_1"]["all"]
    out += _md_table(
        ["slip type", "speed", *CURVATURES, "total"],
        [[r["slip_type"], r["speed"], *(r[c] for c in CURVATURES), r["total"]] for r in table],
    )
    out += _readme_contact(card)
    out += ["", "## Files", ""]
    out += [f"- **{name}**: {text}" for name, text in card["files"].items()]
    if card.get("mat_dropped"):
        out += ["", "Not in `mat/` (the thesis loader fails on a `data.mat` of one window):", ""]
        out += [f"- {d['trial_id']}: {d['reason']}" for d in card["mat_dropped"]]
    out += ["", "## Source trials", ""]
    out += _md_table(
        ["trial", "split", "file", "sha256", "windows"],
        [
            [t["trial_id"], t["split"], t["file"], f"`{t['sha256']}`", sum(t["windows"].values())]
            for t in card["trials"]
        ],
    )
    if card["skipped"]:
        out += ["", "## Skipped trials", ""]
        out += [f"- {s['file']}: {s['reason']}" for s in card["skipped"]]
    if card.get("marked_bad"):
        out += ["", "## Trials marked bad (left out)", ""]
        out += [f"- {b['file']}" + (f": {b['note']}" if b["note"] else "") for b in card["marked_bad"]]
    if card.get("damaged_chunks"):
        out += ["", "## Damaged chunks left out (they fail their CRC)", ""]
        out += [f"- {d['file']}: {d['chunk']}" for d in card["damaged_chunks"]]
    return "\n".join(out) + "\n"
