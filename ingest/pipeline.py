"""The ingest stage: telemetry -> consistent motion -> IMU, GNSS and baro streams -> MCAP."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

import foundation
from fusion import earth
from fusion.profile import TRANSPORT, Envelope, Profile, load_profile
from fusion.rotation import wrap_pi
from fusion.states import BLOCKS
from fusion.streams import ImuStream, Streams, TruthStream
from ingest.attitude import derive_attitude
from ingest.cache import columns_digest
from ingest.gnss import simulate_gnss
from ingest.imu import ImuSimulator, draw_errors
from ingest.mcap_write import BlockFeed, as_stored, stored_angles, stored_times, write_mcap
from ingest.reconstruction import Reconstruction, reconstruct
from ingest.trajectory import FitSettings, Trajectory

if TYPE_CHECKING:
    from ingest.telemetry import Telemetry
from foundation.progress import Stages

#: steps synthesised at once; fixed so that a seed gives the same noise whatever the flight
BLOCK_STEPS = 1 << 16
__all__ = ["IngestReport", "build_streams", "derive_attitude", "fit_motion", "ingest"]


@dataclass
class IngestReport:
    """What ingest measured and wrote.

    residual_rms : RMS of spline minus samples per channel (m, m/s, rad)
    sensor_rms : RMS of recorded minus trajectory specific force (m/s^2) and rate (rad/s) per
    axis, when the telemetry has them
    reconstruction : what the reconstruction stage found (masks, dropped channels, noise
    estimates, cut-offs, envelope figures and verdict); None for logs that skip it
    """

    duration_s: float
    samples_in: int
    steps: int
    residual_rms: dict[str, NDArray] = field(default_factory=dict)
    sensor_rms: dict[str, NDArray] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    output: Path | None = None
    output_bytes: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    reconstruction: Reconstruction | None = None


def fit_motion(
    tel: Telemetry, settings: FitSettings, report: IngestReport, envelope: Envelope = TRANSPORT
) -> Trajectory:
    """The reconstructed motion of the telemetry (:func:`ingest.reconstruction.reconstruct`):
    channels checked against each other, noise estimated, splines smoothed as the data say,
    what it lacks derived (with a warning that says so), its envelope judged."""
    if tel.v_n is None:
        report.warnings.append(
            "no velocity columns: velocity is the derivative of the position spline."
        )
    if tel.euler is None:
        report.warnings.append(
            "no attitude columns: heading from track, pitch from flight-path angle, roll from "
            "a coordinated turn."
        )
    traj, rec, euler = reconstruct(tel, settings, envelope)
    report.reconstruction = rec
    report.warnings.extend(rec.warnings())
    if rec.verdict != "inside":
        report.warnings.append(f"the reconstructed motion is {rec.verdict}.")
    mo = traj.at(tel.t)
    m, n = earth.principal_radii(tel.lat)
    d_lon = wrap_pi(mo.lon - tel.lon)
    report.residual_rms["position_nhe_m"] = _rms(
        np.stack(
            [(mo.lat - tel.lat) * (m + tel.h), mo.h - tel.h, d_lon * (n + tel.h) * np.cos(tel.lat)],
            -1,
        )
    )
    if tel.v_n is not None:
        report.residual_rms["velocity_nhe_mps"] = _rms(mo.v_n - tel.v_n)
    d_att = mo.euler - euler
    d_att[:, 0] = wrap_pi(d_att[:, 0])
    report.residual_rms["attitude_rad"] = _rms(d_att)
    if tel.f_b is not None or tel.w_b is not None:
        f_b, w_b = mo.sensed()
        if tel.f_b is not None:
            report.sensor_rms["specific_force_mps2"] = _rms(tel.f_b - f_b)
        if tel.w_b is not None:
            report.sensor_rms["rate_radps"] = _rms(tel.w_b - w_b)
    return traj


def _rms(x: NDArray) -> NDArray:
    return np.sqrt(np.mean(np.square(x), axis=0))


@dataclass
class MotionGrid:
    """The seed-independent part of the synthesis: the truth at ``rate_hz`` and the ideal
    (error-free) increments of each step, ``dtheta`` and ``dvel`` (K, 3)."""

    truth: TruthStream
    dtheta: NDArray
    dvel: NDArray


def _steps(traj: Trajectory, rate_hz: float) -> int:
    t0, t1 = traj.span
    return int(np.floor((t1 - t0) * rate_hz + 1e-6))


def _epochs(traj: Trajectory, rate_hz: float, start: int, stop: int) -> NDArray:
    """The epochs ``start .. stop - 1`` of the grid ``t0 + k / rate_hz`` (s): any block of
    them equals the same slice of the whole grid, so the grid is never held whole."""
    return traj.span[0] + np.arange(start, stop) / rate_hz


def _blocks(steps: int) -> list[slice]:
    return [
        slice(b * BLOCK_STEPS, min((b + 1) * BLOCK_STEPS, steps))
        for b in range(-(-steps // BLOCK_STEPS))
    ]


def _fill(whole: TruthStream, start: int, part: TruthStream) -> None:
    """Copy the block ``part`` into ``whole`` from sample ``start``."""
    for name, values in vars(part).items():
        getattr(whole, name)[start : start + len(values)] = values


def _truth_block(traj: Trajectory, rate_hz: float, sl: slice, steps: int, grid: NDArray):
    """The truth of the steps ``sl`` (the last block also the end), its times and angles as an
    MCAP stores them (:func:`ingest.mcap_write.stored_times`, ``stored_angles``); ``grid``: the
    epochs ``sl.start .. sl.stop`` (:func:`_epochs`)."""
    last = sl.stop >= steps
    nav = traj.navigation(grid if last else grid[:-1])
    return TruthStream(
        t=stored_times(grid if last else grid[:-1]),
        lat=stored_angles(nav[:, 0]),
        lon=stored_angles(nav[:, 1]),
        h=nav[:, 2],
        v_n=nav[:, 3:6],
        euler=nav[:, 6:9],
    )


def motion_grid(traj: Trajectory, rate_hz: float) -> MotionGrid:
    """Truth and ideal increments at ``rate_hz``, the same blocks as :func:`synthesise`."""
    truth = TruthStream.empty(_steps(traj, rate_hz) + 1)
    steps = len(truth.t) - 1
    dtheta, dvel = np.empty((steps, 3)), np.empty((steps, 3))
    for sl in _blocks(steps):
        grid = _epochs(traj, rate_hz, sl.start, sl.stop + 1)
        _fill(truth, sl.start, _truth_block(traj, rate_hz, sl, steps, grid))
        dtheta[sl], dvel[sl] = traj.increments(grid)
    return MotionGrid(truth, dtheta, dvel)


@dataclass
class Synthesis:
    """One seed's synthesis, to be run block by block: the drawn ``errors``, the generator the
    GNSS is drawn with next, the flight's ``steps`` and ``blocks``, an iterator of (the first
    step, the truth block, the IMU block), in order; the truth's blocks hold one more sample
    at the end, the last step's end."""

    errors: dict[str, NDArray]
    rng_gnss: np.random.Generator
    steps: int
    blocks: Iterator[tuple[int, TruthStream, ImuStream]]

    def feed(self, traj: Trajectory, rate_hz: float) -> BlockFeed:
        """The blocks as the MCAP writer takes them, made while it writes."""

        def times(a: int, b: int) -> NDArray:
            return stored_times(_epochs(traj, rate_hz, a, b))

        return BlockFeed(self.blocks, self.steps, len(_blocks(self.steps)), times)


def synthesis(
    traj: Trajectory,
    profile: Profile,
    seed: int,
    rate_hz: float,
    motion: MotionGrid | None = None,
    advance: Callable[[], None] | None = None,
) -> Synthesis:
    """Truth at ``rate_hz`` and the IMU's increments with the drawn errors, block by block, in
    the form an MCAP stores them (:func:`ingest.mcap_write.as_stored`); each block's motion is
    computed, used and dropped. ``motion`` (:func:`motion_grid` of ``traj`` at ``rate_hz``)
    gives the truth and the ideal increments already computed: the same blocks, views of it.
    ``advance()`` is called after each block (a progress bar)."""
    rng_errors, rng_noise, rng_gnss = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)
    )
    errors = draw_errors(profile, rng_errors)
    sim = ImuSimulator(profile, errors, rng_noise)
    steps = _steps(traj, rate_hz)

    def blocks() -> Iterator[tuple[int, TruthStream, ImuStream]]:
        for sl in _blocks(steps):  # the noise is drawn block by block: the same for every flight
            grid = _epochs(traj, rate_hz, sl.start, sl.stop + 1)
            dt = np.diff(grid)  # from the grid itself, not from its stored (ns) times
            if motion is None:
                truth = _truth_block(traj, rate_hz, sl, steps, grid)
                ideal_th, ideal_dv = traj.increments(grid)
            else:
                truth = motion.truth.block(sl.start, sl.stop + (sl.stop >= steps))
                ideal_th, ideal_dv = motion.dtheta[sl], motion.dvel[sl]
            dtheta, dvel = sim.apply(ideal_th, ideal_dv, dt)
            yield (
                sl.start,
                truth,
                ImuStream(t=stored_times(grid[1:]), dt=dt, dtheta=dtheta, dvel=dvel),
            )
            if advance is not None:
                advance()

    return Synthesis(errors, rng_gnss, steps, blocks())


def synthesise(
    traj: Trajectory,
    profile: Profile,
    seed: int,
    rate_hz: float,
    stages: Stages | None = None,
    motion: MotionGrid | None = None,
) -> tuple[TruthStream, ImuStream, dict[str, NDArray], np.random.Generator]:
    """:func:`synthesis` held whole: (truth, IMU, drawn errors, the GNSS's generator). With
    ``motion``, the truth is its own arrays."""
    stages = stages or Stages(quiet=True)
    steps = _steps(traj, rate_hz)
    truth = TruthStream.empty(steps + 1) if motion is None else motion.truth
    dt, dtheta, dvel = np.empty(steps), np.empty((steps, 3)), np.empty((steps, 3))
    with stages.stage("IMU synthesis", len(_blocks(steps))) as advance:
        syn = synthesis(traj, profile, seed, rate_hz, motion, advance)
        for start, truth_block, imu_block in syn.blocks:
            if motion is None:
                _fill(truth, start, truth_block)
            sl = slice(start, start + len(imu_block))
            dt[sl], dtheta[sl], dvel[sl] = imu_block.dt, imu_block.dtheta, imu_block.dvel
    imu = ImuStream(t=truth.t[1:], dt=dt, dtheta=dtheta, dvel=dvel)  # stamped at each end
    return truth, imu, syn.errors, syn.rng_gnss


def errors_metadata(errors: dict[str, NDArray]) -> dict[str, float]:
    """Drawn errors as ``{"gyro_bias/x": value_SI, ...}`` (layout names)."""
    return {
        f"{name}/{comp}": float(v)
        for name, vals in errors.items()
        for comp, v in zip(BLOCKS[name].components, vals, strict=True)
    }


def build_streams(
    tel: Telemetry,
    profile: Profile,
    seed: int = 0,
    rate_hz: float = 100.0,
    settings: FitSettings = FitSettings(),
    stages: Stages | None = None,
    reuse: bool = False,
    stream: bool = False,
) -> tuple[Streams, IngestReport]:
    """Everything ingest computes, in memory; with ``stream``, the IMU and the truth are a
    :class:`ingest.mcap_write.BlockFeed` instead, made block by block as :func:`write` writes
    them (for a flight too long to hold, :data:`ingest.mcap_blocks.HOLD_STEPS`).

    ``reuse=True`` (the workers of compare and sweep, one task per seed) keeps the seed-free
    part -- the reconstructed motion and :func:`motion_grid` -- of the last flight, fit
    settings, envelope and rate this process ingested, and starts from it when they come
    again: the same streams, bit for bit, without refitting and re-evaluating the flight for
    every seed. The kept flight's truth arrays are shared by the streams of every seed (change
    none in place, as for the runs of one task); it costs the flight's truth and ideal
    increments in memory (~150 MB for 3 h at 100 Hz) until another flight replaces it."""
    # a column map's [noise] (e.g. ADS-B's metres of position noise) is the reconstruction's
    # prior (tel.noise), used where the data cannot tell
    report = IngestReport(duration_s=float(tel.t[-1] - tel.t[0]), samples_in=len(tel.t), steps=0)
    report.warnings.extend(tel.warnings)
    stages = stages or Stages(quiet=True)
    envelope = profile.envelope or TRANSPORT
    key = _motion_key(tel, settings, envelope, rate_hz) if reuse else None
    kept = _recall(key)
    with stages.stage("reconstruction", 1):
        if kept is None:
            fit = IngestReport(duration_s=0.0, samples_in=0, steps=0)  # the fit's findings
            traj = fit_motion(tel, settings, fit, envelope)
        else:
            traj, fit = kept.traj, kept.fit
    report.warnings.extend(fit.warnings)
    report.residual_rms, report.sensor_rms = dict(fit.residual_rms), dict(fit.sensor_rms)
    report.reconstruction = fit.reconstruction
    motion = None if kept is None else kept.grid
    if key is not None and kept is None:
        with stages.stage("truth and ideal increments", 1):
            motion = motion_grid(traj, rate_hz)
        _keep(key, _Motion(traj, fit, motion))
    if stream:
        syn = synthesis(traj, profile, seed, rate_hz, motion)
        imu = truth = syn.feed(traj, rate_hz)
        errors, rng_gnss = syn.errors, syn.rng_gnss
    else:
        truth, imu, errors, rng_gnss = synthesise(traj, profile, seed, rate_hz, stages, motion)
    with stages.stage("GNSS synthesis", 1):
        gnss, baro, baro_offset = simulate_gnss(traj, profile, rng_gnss)
    if stream:  # the truth at the fixes, where the filter's epochs end (fusion.filter.setup)
        k = np.rint((gnss.t - traj.span[0]) * rate_hz).astype(np.int64)
        imu.keep(np.unique(k[(k >= 0) & (k <= len(imu))]))
    report.steps = len(imu)
    metadata = {
        "run": {
            "tool": "replay",
            "version": foundation.__version__,
            "seed": seed,
            "rate_hz": rate_hz,
            "input": str(tel.source),
            "input_name": Path(tel.source).name,
            "input_sha256": tel.sha256,
            "t0_in_file_s": float(tel.t0),
            **_utc_start(float(tel.t0)),
        },
        "profile": {"name": profile.name, "source": profile.source, "toml": profile.quoted},
        "errors": errors_metadata(errors) | {"baro_bias/h": baro_offset},
        "fit": {k: float(v) for k, v in vars(settings).items()},
        "residuals": {k: v.tolist() for k, v in report.residual_rms.items()},
        "reconstruction": report.reconstruction.metadata(),
    }
    json.dumps(metadata)  # fail here, not halfway through the MCAP, if something is not JSON
    streams = Streams(
        imu=imu, truth=truth, gnss=gnss, baro=baro, telemetry=tel.rows, metadata=metadata
    )
    # exactly what the MCAP gives back, so a run on fresh streams equals one on a reused file
    return as_stored(streams, stored=("imu", "truth")), report


@dataclass
class _Motion:
    """What ingest computes of a flight whatever the seed: the reconstructed motion, the
    fit's findings (an :class:`IngestReport` holding only them) and the motion's grid."""

    traj: Trajectory
    fit: IngestReport
    grid: MotionGrid


#: the last flight ingested with ``reuse=True`` in this process: (its key, its motion)
_kept: tuple[tuple, _Motion] | None = None


def _motion_key(tel: Telemetry, settings: FitSettings, envelope: Envelope, rate_hz: float):
    """Everything the seed-free part depends on: the file's SHA-256 and every array and value
    of the telemetry the reconstruction reads (two segments of one file differ), the fit
    settings, the envelope and the rate."""
    h = hashlib.sha256()
    for f in dataclasses.fields(tel):
        if f.name in ("rows", "warnings"):  # provenance, not read by the reconstruction
            continue
        v = getattr(tel, f.name)
        h.update(f.name.encode())
        if isinstance(v, np.ndarray):
            h.update(f"{v.dtype.str}{v.shape}".encode())
            h.update(np.ascontiguousarray(v).tobytes())
        else:
            h.update(repr(v).encode())
    return (h.hexdigest(), settings, envelope, float(rate_hz))


def _recall(key: tuple | None) -> _Motion | None:
    """The kept motion if its key is ``key``; any other is dropped (one flight held)."""
    global _kept
    if key is None:
        return None
    if _kept is not None and _kept[0] == key:
        return _kept[1]
    _kept = None
    return None


def _keep(key: tuple, motion: _Motion) -> None:
    global _kept
    _kept = (key, motion)


def _utc_start(t0_in_file_s: float) -> dict:
    """The flight's UTC start when the file's clock is unix seconds (ADS-B, GPS loggers)."""
    from ingest.rawlog import is_unix_time, utc_text

    if not is_unix_time(np.array([t0_in_file_s])):
        return {}
    return {"utc_start": utc_text(t0_in_file_s), "utc_start_unix_s": t0_in_file_s}


def ingest(
    csv: str | Path,
    out: str | Path | None = None,
    imu: str = "navigation",
    seed: int = 0,
    columns: str | Path | None = None,
    rate_hz: float = 100.0,
    stages: Stages | None = None,
) -> tuple[Streams, IngestReport]:
    """Read ``csv``, synthesise the streams, write them to ``out`` (default: beside the input)."""
    from foundation.atomic import refuse_input_as_output
    from ingest.telemetry import read_telemetry

    out = Path(out) if out is not None else Path(csv).with_suffix(".mcap")
    refuse_input_as_output(csv, out)  # before any work
    stages = stages or Stages(quiet=True)
    with stages.stage("CSV read", 1):
        tel = read_telemetry(csv, columns)
    profile = load_profile(imu)
    stream = _too_long(tel, rate_hz)
    streams, report = build_streams(tel, profile, seed, rate_hz, stages=stages, stream=stream)
    streams = write(out, streams, tel.t, stages)
    report.output, report.output_bytes = out, out.stat().st_size
    report.timings = dict(stages.timings)
    return streams, report


def ingest_segments(
    source: str | Path,
    out: str | Path | None = None,
    imu: str = "navigation",
    seed: int = 0,
    columns: str | Path | None = None,
    rate_hz: float = 100.0,
    stages: Stages | None = None,
    fmt: str = "auto",
    force: bool = True,
    cache_key: str | None = None,
    aircraft: str | None = None,
) -> list[tuple[Streams, IngestReport]]:
    """Read any input ``replay`` takes and write one MCAP per segment (:mod:`ingest.segments`).

    A telemetry CSV is read with rows sorted and long gaps split, each segment ingested like a
    file of its own (seed ``seed + i``); a PX4 ULog or an IMU + GNSS CSV (:mod:`ingest.ulog`)
    gives its streams directly. One output, ``out`` (default: beside the input), holds every
    segment (:func:`ingest.segments.join_streams`); ``force=False`` refuses to replace it.
    ``cache_key`` goes into each segment's ``run`` metadata (:mod:`ingest.cache`); ``aircraft``
    picks one aircraft of a file holding several (:func:`ingest.telemetry.read_telemetry`).
    """
    from ingest.segments import join_streams, split_segments
    from ingest.telemetry import read_telemetry
    from ingest.ulog import detect_format, read_imu_log

    source = Path(source)
    stages = stages or Stages(quiet=True)
    kind = detect_format(source, fmt)
    out = Path(out) if out is not None else source.with_suffix(".mcap")
    parts: list[tuple[Streams, IngestReport, NDArray | None]] = []
    if kind == "telemetry":
        with stages.stage("CSV read", 1):
            tel = read_telemetry(source, columns, sort=True, split=True, aircraft=aircraft)
        segments = split_segments(tel)
        profile = load_profile(imu)
        n = len(segments)
        _refuse_outputs(source, [out], force)
        # one segment too long to hold is written block by block (several are joined whole)
        stream = n == 1 and _too_long(segments[0], rate_hz)
        for i, seg in enumerate(segments):
            streams, report = build_streams(
                seg, profile, seed + i, rate_hz, stages=stages, stream=stream
            )
            streams.metadata["run"] |= {
                "segment": i + 1,
                "segments": n,
                "columns_sha256": columns_digest(columns),
                "cache_key": cache_key,
            }
            if n > 1:
                report.warnings.append(
                    f"segment {i + 1} of {n}: {seg.t[0]:.0f}-{seg.t[-1]:.0f} s, lines "
                    f"{int(seg.line[0])}-{int(seg.line[-1])}, seed {seed + i}."
                )
            parts.append((streams, report, seg.t))
    else:
        _refuse_outputs(source, [out], force)
        streams, report = read_imu_log(source, kind, rate_hz=rate_hz, stages=stages)
        parts.append((streams, report, None))
    joined = join_streams([streams for streams, _, _ in parts])
    times = [tel_t for _, _, tel_t in parts]
    written = write(out, joined, None if times[0] is None else np.concatenate(times), stages)
    if len(parts) == 1:
        parts = [(written, parts[0][1], None)]
    results = []
    for streams, report, _ in parts:
        report.output, report.output_bytes = out, out.stat().st_size
        report.timings = dict(stages.timings)
        results.append((streams, report))
    return results


def _too_long(tel: Telemetry, rate_hz: float) -> bool:
    """Whether the flight of ``tel`` at ``rate_hz`` has more steps than a run holds whole."""
    from ingest.mcap_blocks import HOLD_STEPS

    return float(tel.t[-1] - tel.t[0]) * rate_hz > HOLD_STEPS


def write(out: Path, streams: Streams, telemetry_t: NDArray | None, stages: Stages) -> Streams:
    """Write the MCAP of ``streams``; streams whose IMU and truth are made as they are written
    (:func:`build_streams` with ``stream``) come back with them read from the file, a block at
    a time (:mod:`ingest.mcap_blocks`)."""
    from ingest.mcap_blocks import StoredImu
    from ingest.mcap_read import read_mcap

    feed = streams.imu if isinstance(streams.imu, BlockFeed) else None
    if feed is None:
        with stages.stage("MCAP write", 1):
            write_mcap(out, streams, telemetry_t=telemetry_t)
        return streams
    with stages.stage("IMU synthesis + MCAP write", feed.count) as advance:
        feed.on_block = advance
        write_mcap(out, streams, telemetry_t=telemetry_t)
    stored = read_mcap(out, hold_steps=0)
    if isinstance(stored.imu, StoredImu):  # what the feed saw, so as not to read it again
        stored.imu.median = feed.dt_counts.median()
        stored.truth.kept = feed.kept()
    return dataclasses.replace(streams, imu=stored.imu, truth=stored.truth)


def _refuse_outputs(source: Path, paths: list[Path], force: bool) -> None:
    """The input is never an output; existing outputs are kept unless ``force``."""
    from foundation.atomic import refuse_existing, refuse_input_as_output

    for path in paths:
        refuse_input_as_output(source, path)
        refuse_existing(path, force)
