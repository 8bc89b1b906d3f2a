"""The recording of ``replay compare``: every run's radial error and the ensemble against the
filters' sigma, per configuration, on ``flight_time``. Apart from :mod:`recordings.studies`,
whose observability and sensitivity studies import the whole study machinery, which compare
does not need (0.9 s of its start-up)."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from foundation.atomic import atomic_output
from recordings import TIMELINE
from recordings import blueprint as bp
from recordings.rrd import new_stream
from recordings.series import lines, send_series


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
