"""Statistics of an experiment's runs over seeds: per configuration, paired on the same data.

:func:`summarise` gives each configuration's figures over its finished runs, :func:`paired`
and :func:`paired_table` a challenger against a baseline seed by seed (sign test), and
:func:`summary_table` / :func:`markdown_table` the tables ``replay compare`` and
``replay sweep`` print and record.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np


def _finite(values: Iterable) -> np.ndarray:
    a = np.array([np.nan if v is None else v for v in values], dtype=float)
    return a[np.isfinite(a)]


def summarise(rows: list[dict], labels: list[str]) -> list[dict]:
    """Per configuration: statistics of the figures over its finished runs."""
    out = []
    for label in labels:
        rs = [r for r in rows if r.get("label") == label and r.get("status") == "ok"]
        end = _finite(r.get("radial_end_m") for r in rs)
        sig = _finite(r.get("sigma_end_m") for r in rs)
        s = {"label": label, "runs": len(rs)}
        s["end_mean"] = float(end.mean()) if len(end) else math.nan
        s["end_median"] = float(np.median(end)) if len(end) else math.nan
        s["end_p95"] = float(np.percentile(end, 95)) if len(end) else math.nan
        s["end_rms"] = float(np.sqrt(np.mean(end**2))) if len(end) else math.nan
        s["sigma_rms"] = float(np.sqrt(np.mean(sig**2))) if len(sig) else math.nan
        for name in (
            "radial_max_m",
            "rms_horizontal_m",
            "nees_in_band",
            "nees_mean",
            "time_filter_s",
            "smooth_radial_max_m",
            "smooth_radial_rms_m",
            "radial_rms_m",
        ):
            v = _finite(r.get(name) for r in rs)
            s[name] = float(v.mean()) if len(v) else math.nan
        out.append(s)
    return out


def paired(rows: list[dict], a: str, b: str) -> dict:
    """Config ``b`` against ``a`` seed by seed (same data): share of seeds where b's error at
    the outage end is smaller, and the median ratio b / a."""
    ea = {r["seed"]: r.get("radial_end_m") for r in rows if r["label"] == a and r["status"] == "ok"}
    eb = {r["seed"]: r.get("radial_end_m") for r in rows if r["label"] == b and r["status"] == "ok"}
    seeds = [s for s in ea if s in eb and ea[s] is not None and eb[s] is not None]
    if not seeds:
        return {"n": 0, "wins": math.nan, "median_ratio": math.nan}
    ratio = np.array([eb[s] / ea[s] for s in seeds])
    return {
        "n": len(seeds),
        "wins": float(np.mean(ratio < 1.0)),
        "median_ratio": float(np.median(ratio)),
    }


#: the method's claims as pairs (baseline, challenger) of the standard variants' labels
CLAIM_PAIRS = (
    ("33 states, theoretical", "33 states, recommended"),
    ("15 states, theoretical", "15 states, recommended"),
    ("15 states, theoretical", "33 states, theoretical"),
    ("15 states, recommended", "33 states, recommended"),
)


def _p_value(p: float) -> str:
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def sign_test_p(wins: int, n: int) -> float:
    """Exact two-sided sign test: the probability, with each of ``n`` paired runs equally likely
    to go either way, of a split at least as uneven as ``wins`` of ``n`` (``binomtest(wins, n,
    0.5)``, written out in integers: importing ``scipy.stats`` for it cost compare 0.35 s)."""
    tail = sum(math.comb(n, k) for k in range(min(wins, n - wins) + 1))
    return min(1.0, 2 * tail / 2**n)


def paired_table(rows: list[dict], pairs=CLAIM_PAIRS):
    """Challenger against baseline on the same data, seed by seed: runs where its error at the
    outage end is smaller, the median and geometric-mean ratio, and a two-sided sign test."""
    from foundation.progress import table

    labels = {r["label"] for r in rows}
    body = []
    for a, b in pairs:
        if a not in labels or b not in labels:
            continue
        ea = {r["seed"]: r.get("radial_end_m") for r in rows if r["label"] == a}
        eb = {r["seed"]: r.get("radial_end_m") for r in rows if r["label"] == b}
        ratio = _finite(eb[s] / ea[s] for s in ea if s in eb and ea[s] and eb[s] is not None)
        if not len(ratio):
            continue
        wins = int(np.sum(ratio < 1.0))
        body.append(
            [
                f"{b} vs {a}",
                f"{wins}/{len(ratio)}",
                f"{np.median(ratio):.2f}",
                f"{np.exp(np.mean(np.log(ratio))):.2f}",
                _p_value(sign_test_p(wins, len(ratio))),
            ]
        )
    cols = ["radial error at the outage end", "better", "median ratio", "geo-mean ratio", "p"]
    return table("paired, same data (p: two-sided sign test)", cols, body) if body else None


def summary_table(rows: list[dict], labels: list[str], title: str, smooth: bool = False):
    """The rich table of :func:`summarise` (its legend: :data:`TABLE_LEGEND`)."""
    from foundation.progress import table

    stats = summarise(rows, labels)
    ref = labels[0]
    cols = ["configuration", "n", "end mean", "end med", "end p95", "end/σ", "max"]
    cols += ["smoothed max"] if smooth else []
    cols += ["RMS GNSS", "NEES ok", "vs first", "t filter"]
    body = []
    for s in stats:
        p = paired(rows, ref, s["label"])
        line = [
            s["label"],
            s["runs"],
            f"{s['end_mean']:.1f}",
            f"{s['end_median']:.1f}",
            f"{s['end_p95']:.1f}",
            f"{s['end_rms'] / s['sigma_rms']:.2f}" if s["sigma_rms"] > 0 else "-",
            f"{s['radial_max_m']:.1f}",
        ]
        line += [f"{s['smooth_radial_max_m']:.1f}"] if smooth else []
        line += [
            f"{s['rms_horizontal_m']:.2f}",
            f"{s['nees_in_band'] * 100:.0f} %",
            "-"
            if s["label"] == ref
            else f"{p['wins'] * p['n']:.0f}/{p['n']}, {p['median_ratio']:.2f}",
            f"{s['time_filter_s']:.1f}",
        ]
        body.append(line)
    return table(title, cols, body)


TABLE_LEGEND = (
    "end: radial horizontal error at the outage end, m (mean, median, 95th percentile over the "
    "runs); end/σ: RMS of those errors over the RMS of the filters' own 1σ there (1 = "
    "consistent); max: mean of the maximum radial error within the outage, m; RMS GNSS: "
    "horizontal position RMS while GNSS is used, m; NEES ok: share of the steps with the "
    "navigation NEES inside its 95 % band; vs first: runs where the end error is below the first "
    "configuration's on the same data, and the median ratio to it; t filter: s per run."
)


def markdown_table(rows: list[dict], labels: list[str]) -> str:
    stats = summarise(rows, labels)
    head = (
        "| configuration | runs | radial at outage end, mean / median / p95 (m) | RMS / RMS σ "
        "| max in outage (m) | horizontal RMS with GNSS (m) | NEES in band |\n|---|---|---|---|"
        "---|---|---|\n"
    )
    lines = [
        f"| {s['label']} | {s['runs']} | {s['end_mean']:.0f} / {s['end_median']:.0f} / "
        f"{s['end_p95']:.0f} | {s['end_rms'] / s['sigma_rms']:.2f} | {s['radial_max_m']:.0f} | "
        f"{s['rms_horizontal_m']:.2f} | {s['nees_in_band'] * 100:.0f} % |"
        for s in stats
    ]
    return head + "\n".join(lines) + "\n"
