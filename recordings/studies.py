"""Recordings of the studies that are not one run: ``replay compare``'s ensemble of runs, and
the observability and sensitivity studies (tables as text, bar charts), so that every ``.rrd``
is written here."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from foundation.atomic import atomic_output
from fusion import error_budget as eb
from ingest.motion_study import NOTIONS, MotionStudy, class_table, legend
from ingest.motions import MOTIONS
from recordings import TIMELINE
from recordings import blueprint as bp
from recordings.rrd import new_stream
from recordings.series import lines, send_series


def write_study(
    path: str | Path,
    application_id: str,
    documents: dict[str, str],
    bars: dict[str, np.ndarray],
    force: bool = True,
) -> Path:
    """A study without a timeline: static text documents (markdown) and bar charts, by entity
    path; all or nothing."""
    rec = new_stream(application_id, f"{application_id}-study")
    with atomic_output(path, force=force) as tmp:
        try:
            rec.save(tmp)
            for entity, text in documents.items():
                rec.log(entity, rr.TextDocument(text, media_type="text/markdown"), static=True)
            for entity, values in bars.items():
                rec.log(entity, rr.BarChart(np.asarray(values, dtype=float)), static=True)
            rec.flush()
        finally:
            rec.disconnect()
    return Path(path)


def write_observability_rrd(path: Path, studies: list[MotionStudy], force: bool) -> None:
    """Bar charts of the shares, sigma ratios and singular values per motion, the tables as
    text (:func:`write_study`): the recording of ``replay observability``."""
    names = studies[0].names
    heads = ["quantity"] + [s.name for s in studies]
    md = []
    for which, title in NOTIONS.items():
        md += [f"### {title}", "", "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
        md += ["| " + " | ".join(r) + " |" for r in class_table(studies, which)]
        md += [""]
    md += [f"legend: {legend()}", "", "quantities (bars, in this order):"]
    md += [f"{i}. {n}" for i, n in enumerate(names)]
    documents, bars = {"observability/table": "\n".join(md)}, {}
    for s in studies:
        base = f"observability/{MOTIONS[s.name].number}_{s.name}"
        bars |= {
            f"{base}/null_share_algebraic": [c.algebraic.null_share for c in s.cells],
            f"{base}/sigma_ratio_noise_free": [c.noise_free_ratio for c in s.cells],
            f"{base}/sigma_ratio_filter": [c.estimability.ratio for c in s.cells],
            f"{base}/log10_singular_values": np.log10(np.maximum(s.spectrum.singular, 1e-300)),
        }
        documents[f"{base}/classes"] = "\n".join(
            f"{n}: algebraic {c.algebraic.symbol}, estimability {c.estimability.symbol}"
            + (f" ({c.reason()})" if not c.agree else "")
            for n, c in zip(names, s.cells, strict=True)
        )
    write_study(path, "replay-observability", documents, bars, force=force)


def write_sensitivity_rrd(path: Path, responses: list[eb.Response], rows, heads) -> None:
    """The recording of ``replay sensitivity``: its table (``rows`` under ``heads``) as text,
    the shares dr* of every error and of every kind as bar charts per condition."""
    md = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    md += ["", "bars: " + ", ".join(responses[0].names)]
    documents, bars = {"sensitivity/table": "\n".join(md)}, {}
    for i, r in enumerate(responses):
        base = f"sensitivity/{i}_{r.label.split()[0]}"
        bars[f"{base}/dr_star_percent"] = r.shares
        bars[f"{base}/by_kind_percent"] = list(eb.kind_totals(r.names, r.shares).values())
        documents[f"{base}/label"] = r.label
    write_study(path, "replay-sensitivity", documents, bars)


def _slug(label: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_")


def write_compare_recording(
    path: str | Path, rows: list[dict], labels: list[str], table: str, force: bool = True
) -> Path:
    """One ``.rrd`` to compare the runs, on ``flight_time``.

    ``compare/<config>/runs/seed_<i>``: each run's radial error (m); ``compare/<config>/ensemble``
    [RMS over runs, RMS of the filters' sigma, 95th percentile] of the radial error, on the
    steps all runs share; ``compare/ensemble/rms`` and ``compare/ensemble/sigma``: one series
    per configuration; ``compare/table``: the summary ``table`` (markdown).
    """
    palette = [
        [31, 119, 180],
        [214, 39, 40],
        [44, 160, 44],
        [255, 127, 14],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
    ]
    ens_rms, ens_sig, t_common = {}, {}, None
    curves = {lab: [r for r in rows if r["label"] == lab and "_curves" in r] for lab in labels}
    for rs in curves.values():
        for r in rs:
            t = r["_curves"]["t"]
            t_common = t if t_common is None or len(t) < len(t_common) else t_common
    rec = new_stream("replay-compare", str(hashlib.sha256(json.dumps(labels).encode()).hexdigest()))
    views_runs, views_ens = [], []
    with atomic_output(path, force=force) as tmp:
        try:
            for i, lab in enumerate(labels):
                slug = _slug(lab)
                color = palette[i % len(palette)]
                for r in curves[lab]:
                    c = r["_curves"]
                    send_series(
                        rec,
                        f"compare/{slug}/runs/seed_{r['seed']}",
                        c["t"],
                        c["radial"],
                        lines([f"seed {r['seed']}"], [color], width=1.0),
                    )
                if curves[lab] and t_common is not None:
                    n = len(t_common)
                    rad = np.array([r["_curves"]["radial"][-n:] for r in curves[lab]])
                    sig = np.array([r["_curves"]["sigma"][-n:] for r in curves[lab]])
                    ens_rms[lab] = np.sqrt(np.mean(rad**2, 0))
                    ens_sig[lab] = np.sqrt(np.mean(sig**2, 0))
                    stack = np.stack([ens_rms[lab], ens_sig[lab], np.percentile(rad, 95, 0)], 1)
                    send_series(
                        rec,
                        f"compare/{slug}/ensemble",
                        t_common,
                        stack,
                        lines(
                            ["RMS over runs", "RMS filter sigma", "95th percentile"], bp.BAND_COLORS
                        ),
                    )
                views_runs.append(
                    rrb.TimeSeriesView(origin=f"/compare/{slug}/runs", name=f"{lab}: runs, m")
                )
                views_ens.append(
                    rrb.TimeSeriesView(
                        origin=f"/compare/{slug}/ensemble", name=f"{lab}: ensemble vs sigma, m"
                    )
                )
            if ens_rms:
                names = list(ens_rms)
                cols = [palette[labels.index(n) % len(palette)] for n in names]
                for what, data in (("rms", ens_rms), ("sigma", ens_sig)):
                    send_series(
                        rec,
                        f"compare/ensemble/{what}",
                        t_common,
                        np.stack([data[n] for n in names], 1),
                        lines(names, cols),
                    )
            rec.log(
                "compare/table",
                rr.TextDocument(table, media_type="text/markdown"),
                static=True,
            )
            blueprint = rrb.Blueprint(
                rrb.Tabs(
                    rrb.Vertical(
                        rrb.TimeSeriesView(
                            origin="/compare/ensemble/rms", name="RMS radial error over runs, m"
                        ),
                        rrb.TimeSeriesView(
                            origin="/compare/ensemble/sigma", name="RMS of the filters' sigma, m"
                        ),
                        rrb.TextDocumentView(origin="/compare/table", name="Summary"),
                        name="Ensemble",
                    ),
                    rrb.Grid(*views_ens, grid_columns=2, name="Spread vs sigma"),
                    rrb.Grid(*views_runs, grid_columns=2, name="Runs"),
                    active_tab=0,
                ),
                rrb.TimePanel(timeline=TIMELINE),
                auto_views=False,
                collapse_panels=False,
            )
            rec.save(tmp, default_blueprint=blueprint)
            rec.flush()
        finally:
            rec.disconnect()
    return Path(path)
