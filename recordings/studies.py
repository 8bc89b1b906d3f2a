"""Recordings of the studies that are not one run: ``replay compare``'s ensemble of runs, and
the observability and sensitivity studies (tables as text, bar charts), so that every ``.rrd``
is written here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from foundation.atomic import atomic_output
from fusion import error_budget as eb
from ingest.motion_study import NOTIONS, MotionStudy, class_table, legend
from ingest.motions import MOTIONS
from recordings.rrd import new_stream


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
