"""``replay compare`` and ``replay sweep``: reproducible from the seeds, the same numbers locally
and on a Dask cluster, results streamed and resumed, failures recorded and retried."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from foundation.errors import InputError
from replay import backends, runs, sweep_runs
from replay import experiments as ex
from replay.cli import main
from replay.results import ResultLog


def _read_csv(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


def _numbers(rows: list[dict]) -> dict:
    """Every reproducible column by run key (wall-clock ``time_*`` left out)."""
    return {r["key"]: {k: v for k, v in r.items() if not k.startswith("time_")} for r in rows}


@pytest.mark.slow
def test_compare_twice_gives_identical_numbers(synthetic_csv, tmp_path) -> None:
    """Same command, once on two worker processes and once in this process."""
    outs = []
    for i, jobs in enumerate(("2", "1")):
        csv_out, rrd_out = tmp_path / f"c{i}.csv", tmp_path / f"c{i}.rrd"
        argv = ["compare", str(synthetic_csv), "--outage", "300s", "--runs", "2", "--jobs", jobs]
        assert main(argv + ["-o", str(csv_out), "--rrd", str(rrd_out), "--quiet"]) == 0
        outs.append(_read_csv(csv_out))
    a, b = outs
    assert len(a) == 2 * 4  # seeds x the four variants
    assert [r["key"] for r in a] == [r["key"] for r in b]
    assert _numbers(a) == _numbers(b)
    labels = [r["label"] for r in a[:4]]
    assert labels == [f"{s} states, {t}" for s, t in ex.STANDARD_VARIANTS]
    assert all(r["status"] == "ok" and float(r["radial_end_m"]) > 0 for r in a)
    # one ingest per seed: the four variants of a seed share the same ingest time
    assert len({r["time_ingest_s"] for r in a if r["seed"] == "0"}) == 1
    # the recording: per-run curves and the ensemble against the filters' sigma
    from recordings.reader import load

    frame = load(tmp_path / "c0.rrd", "compare/**")
    cols = set(frame.columns)
    assert "compare/33_states_theoretical/runs/seed_1" in cols
    assert "compare/15_states_recommended/ensemble/RMS filter sigma" in cols
    assert "compare/ensemble/rms/33 states, theoretical" in cols


@pytest.mark.slow
def test_compare_extra_config_and_mismatched_data(synthetic_csv, tmp_path) -> None:
    extra = tmp_path / "extra.toml"
    extra.write_text('label = "33, Q x 3"\nq_scale = 3.0\n')
    plan_cfgs = ex.compare_configs(300.0, None, "navigation", "navigation-gm")
    plan_cfgs += ex.read_config_file(extra, plan_cfgs[0])
    assert plan_cfgs[-1].label == "33, Q x 3" and plan_cfgs[-1].data_profile == "navigation-gm"
    assert all(c.imu == "navigation" for c in plan_cfgs)
    from ingest.telemetry import read_telemetry

    p = sweep_runs.plan(read_telemetry(synthetic_csv), plan_cfgs[:1] + plan_cfgs[-1:], [5])
    rows = sweep_runs.run_compare(p, backends.make_backend(1), quiet=True)
    assert [r["label"] for r in rows] == ["33 states, theoretical", "33, Q x 3"]
    assert all(r["status"] == "ok" and r["data_imu"] == "navigation-gm" for r in rows)
    # different data profile, different key
    same = ex.replace(plan_cfgs[0], data_imu="navigation")
    assert sweep_runs.plan(p.telemetry, [same], [5]).runs[0].key != p.runs[0].key


SPEC = """
input = "{csv}"
seeds = [0, 1]
[defaults]
outage = "300s"
outage_start = 1200
[grid]
states = [33, 15]
"""


@pytest.fixture
def spec(synthetic_csv, tmp_path) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(SPEC.format(csv=synthetic_csv))
    return path


@pytest.mark.slow
def test_sweep_same_numbers_locally_and_on_a_dask_cluster(spec, tmp_path) -> None:
    from distributed import LocalCluster

    s = ex.read_spec(spec)
    assert len(s.configs) == 2 and s.seeds == [0, 1]
    local = tmp_path / "local.jsonl"
    _, rows_local, counts = sweep_runs.run_sweep(s, local, backends.make_backend(1), quiet=True)
    assert counts == {"skipped": 0, "ok": 4, "failed": 0}
    # worker processes: the telemetry and the tasks go over the network, as on a real cluster
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        backend = backends.make_backend(scheduler=cluster.scheduler_address)
        try:
            _, rows_dask, counts = sweep_runs.run_sweep(
                s, tmp_path / "dask.jsonl", backend, quiet=True
            )
        finally:
            backend.close()
    assert counts["ok"] == 4
    assert _numbers(rows_local) == _numbers(rows_dask)
    assert all(r["outage_start_s"] == 1200.0 for r in rows_local)
    # streamed: one complete JSON line per run
    lines = local.read_text().splitlines()
    assert len(lines) == 4 and all(json.loads(x)["status"] == "ok" for x in lines)


@pytest.mark.slow
def test_sweep_resumes_without_redoing_finished_runs(spec, tmp_path) -> None:
    results = tmp_path / "r.jsonl"
    assert main(["sweep", str(spec), "-o", str(results), "--jobs", "1", "--quiet"]) == 0
    first = ResultLog(results).read()
    assert len(first) == 4
    # finished: nothing to do
    s = ex.read_spec(spec)
    _, rows, counts = sweep_runs.run_sweep(s, results, backends.make_backend(1), quiet=True)
    assert counts == {"skipped": 4, "ok": 0, "failed": 0} and len(rows) == 4
    # interrupted mid-write: drop one run and leave a torn line; only that run is redone
    lines = results.read_text().splitlines(keepends=True)
    results.write_text("".join(lines[:3]) + lines[3][:25])
    _, rows, counts = sweep_runs.run_sweep(s, results, backends.make_backend(1), quiet=True)
    assert counts == {"skipped": 3, "ok": 1, "failed": 0}
    again = ResultLog(results).read()
    assert len(again) == 4 and results.read_text().count("\n") == 4
    assert _numbers(first) == _numbers(again)
    assert (results.with_suffix(".csv")).exists()


@pytest.mark.slow
def test_failed_runs_are_recorded_and_retried(spec, tmp_path, monkeypatch) -> None:
    results = tmp_path / "f.jsonl"
    s = ex.read_spec(spec)
    real = runs.run_one

    def flaky(streams, profile, run, curves=False):
        if run.config.states == 15 and run.seed == 1:
            raise RuntimeError("worker lost")
        return real(streams, profile, run, curves)

    monkeypatch.setattr(runs, "run_one", flaky)
    _, rows, counts = sweep_runs.run_sweep(s, results, backends.make_backend(1), quiet=True)
    assert counts == {"skipped": 0, "ok": 3, "failed": 1}
    (bad,) = [r for r in rows if r["status"] == "failed"]
    assert "worker lost" in bad["error"]
    monkeypatch.setattr(runs, "run_one", real)
    _, rows, counts = sweep_runs.run_sweep(s, results, backends.make_backend(1), quiet=True)
    assert counts == {"skipped": 3, "ok": 1, "failed": 0}
    assert all(r["status"] == "ok" for r in rows)


def test_spec_errors_name_the_key(tmp_path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('input = "x.csv"\n[grid]\nstatez = [15]\n')
    with pytest.raises(InputError, match="statez"):
        ex.read_spec(bad)
    bad.write_text('input = "x.csv"\nseeds = "many"\n')
    with pytest.raises(InputError, match="seeds"):
        ex.read_spec(bad)


def test_grid_and_explicit_configurations(tmp_path) -> None:
    path = tmp_path / "g.toml"
    path.write_text(
        'input = "x.csv"\nseeds = {start = 10, count = 3}\n[grid]\ntuning = ["theoretical", '
        '"recommended"]\noutage = ["500s", "2000s"]\n[[config]]\nlabel = "mismatch"\n'
        'data_imu = "navigation-gm"\n'
    )
    s = ex.read_spec(path)
    assert s.seeds == [10, 11, 12]
    assert [(c.tuning, c.outage) for c in s.configs[:4]] == [
        ("theoretical", 500.0),
        ("theoretical", 2000.0),
        ("recommended", 500.0),
        ("recommended", 2000.0),
    ]
    assert s.configs[4].data_profile == "navigation-gm"
    labels = [c.with_label().label for c in s.configs]
    assert len(set(labels)) == 5 and labels[1] == "33 states, theoretical"
    assert np.isclose(s.configs[0].outage, 500.0)


def test_two_sweeps_never_append_to_one_file(spec, tmp_path) -> None:
    results = tmp_path / "busy.jsonl"
    with ResultLog(results).exclusive():
        with pytest.raises(InputError, match="another sweep"):
            sweep_runs.run_sweep(ex.read_spec(spec), results, backends.make_backend(1), quiet=True)


def test_configuration_fields_are_declared_options_and_result_columns() -> None:
    """A RunConfig field is an option of replay/options.py with the same default (where the
    option has one), and the result rows carry every field that decides the numbers."""
    from dataclasses import fields

    from replay.options import OPTIONS
    from replay.results import COLUMNS, CONFIG_COLUMNS, OUTAGE_FIGURES

    config = runs.RunConfig()
    for f in fields(runs.RunConfig):
        assert f.name in OPTIONS, f.name
        declared = OPTIONS[f.name].default
        if declared is not None:
            assert getattr(config, f.name) == declared, f.name
    carried = set(CONFIG_COLUMNS.values()) | {"data_imu", "outage_start"}
    assert {f.name for f in fields(runs.RunConfig)} <= carried | {"data_profile"}
    assert set(CONFIG_COLUMNS) | set(OUTAGE_FIGURES) <= set(COLUMNS)
    row = runs.config_columns(runs.Run(config, 7, "k"))
    assert row["outage_s"] == config.outage and row["seed"] == 7 and row["key"] == "k"


@pytest.mark.slow
def test_compare_smooth_fills_the_smoother_columns(synthetic_csv, tmp_path) -> None:
    """--smooth: every run's row carries the smoother's figures of the first outage, and the
    smoother ends the outage closer to the truth than the filter."""
    from replay.results import SMOOTH_FIGURES

    out = tmp_path / "s.csv"
    argv = ["compare", str(synthetic_csv), "--outage", "300s", "--runs", "1", "--jobs", "1"]
    assert (
        main(argv + ["--smooth", "-o", str(out), "--rrd", str(tmp_path / "s.rrd"), "--quiet"]) == 0
    )
    rows = _read_csv(out)
    assert len(rows) == 4
    for r in rows:
        assert all(np.isfinite(float(r[c])) for c in [*SMOOTH_FIGURES, "smooth_nees_mean"])
        assert float(r["smooth_radial_end_m"]) < float(r["radial_end_m"])


def test_sign_test_equals_scipys_binomtest() -> None:
    from scipy.stats import binomtest

    from replay.run_statistics import sign_test_p

    for n in range(1, 61):
        for wins in range(n + 1):
            assert sign_test_p(wins, n) == pytest.approx(binomtest(wins, n).pvalue, rel=1e-12)
    assert sign_test_p(2, 20) == 2 * (1 + 20 + 190) / 2**20  # C(20, 0..2), both tails
    assert sign_test_p(10, 20) == 1.0
