"""The recording in a real browser: Rerun's web viewer in headless Chromium shows the layout.

A short synthetic run (30 min: rest, take-off, climb, turns, a 200 s outage) is recorded, served
with ``rerun --serve-web`` (web viewer and gRPC on free ports of 127.0.0.1) and opened in
headless Chromium, driven over the DevTools protocol (``websocket-client``, in the ``test``
extra). The test waits until the page has rendered the recording (at most
:data:`RENDER_TIMEOUT_S`), takes a screenshot (``Page.captureScreenshot``) and asserts that the
default layout's Overview tab is drawn with the run's data, not a blank or welcome page: the
viewer is an egui canvas, so its tab names are not in the DOM or the accessibility tree (which
holds only "Rerun Viewer"), and the check is on the pixels: many distinct colours, and the
blueprint's series colours (estimate orange, GNSS cyan, the red 3 sigma band and outage) in
the plots column and, for the orange attitude outline, in the left column.

The screenshot is written to the test's ``tmp_path`` (its path is printed and attached as the
``screenshot`` property) and, where ``REPLAY_SCREENSHOT`` names a file, copied there too.

Needs Chromium (Debian's ``chromium``; ``.ci/run`` installs it in CI): without it the test
skips, saying so; it installs nothing. Every process it starts runs in its own session and is
ended by its process-group id (the ``rerun`` binary, Chromium and Chromium's helpers), and any
helper left behind is found by this test's unique profile path and ended by its pid.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from fusion.filter import FilterConfig, run_filter
from fusion.profile import load_profile
from ingest.pipeline import build_streams
from ingest.telemetry import read_telemetry
from recordings import rrd
from recordings.blueprint import ESTIMATE, GNSS, OUTAGE

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = [
    pytest.mark.skipif(
        CHROMIUM is None,
        reason="no Chromium on PATH (Debian: apt-get install chromium); the browser check needs it",
    ),
    pytest.mark.slow,  # a web viewer and a headless browser: half a minute
]

HOST = "127.0.0.1"
VIEWPORT = (1600, 1000)  #: CSS pixels, scale 1
START_TIMEOUT_S = 30.0  #: for each server to answer
RENDER_TIMEOUT_S = 120.0  #: from navigation to a rendered, settled page
POLL_S = 3.0
STOP_TIMEOUT_S = 10.0
CDP_TIMEOUT_S = 60.0  #: one DevTools call (a screenshot of a busy page can take a while)
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--hide-scrollbars",
    "--mute-audio",
)
OUTAGE_WINDOW = (1300.0, 1500.0)  #: s of the synthetic flight

# What a rendered Overview shows (1600 x 1000): the welcome page has ~1000 colours and none of
# these series colours; the Overview here has 2600-4700 colours, 500-800 orange pixels (plots
# and the attitude outline), 100-6000 cyan (GNSS fixes in the altitude plot, and the map when it
# draws) and 30-700 red (3 sigma band, outage on the map).
MIN_DISTINCT_COLOURS = 1500
COLOUR_TOLERANCE = 20  #: per channel, for anti-aliasing
MIN_PIXELS = {"estimate": 200, "gnss": 60, "red": 30}
PLOTS_COLUMN = 0.62  #: the Overview's plots start right of this fraction of the width
LEFT_COLUMN = 0.55  #: map and attitude views lie left of this fraction


def _rgb(rgba: int) -> np.ndarray:
    return np.array([(rgba >> 24) & 255, (rgba >> 16) & 255, (rgba >> 8) & 255])


SERIES_COLOURS = {
    "estimate": [_rgb(ESTIMATE)],
    "gnss": [_rgb(GNSS)],
    "red": [_rgb(OUTAGE), _rgb(0xEF5350FF)],  # outage on the map, the 3 sigma band
}


# ---------------------------------------------------------------------------------------------
# Processes and the DevTools protocol
# ---------------------------------------------------------------------------------------------


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def rerun_command() -> list[str]:
    """The viewer binary itself (the ``rerun`` script would leave it running when ended)."""
    try:
        import rerun_cli
    except ImportError:  # pragma: no cover - rerun-sdk ships it
        return [sys.executable, "-m", "rerun"]
    binary = Path(rerun_cli.__file__).with_name("rerun")
    return [str(binary)] if binary.exists() else [sys.executable, "-m", "rerun"]


def _pids_with(marker: str) -> list[int]:
    """Processes whose command line contains ``marker`` (this test's unique profile path)."""
    pids = []
    for entry in Path("/proc").glob("[0-9]*"):
        with contextlib.suppress(OSError):
            if marker.encode() in (entry / "cmdline").read_bytes():
                pids.append(int(entry.name))
    return [p for p in pids if p != os.getpid()]


@contextlib.contextmanager
def started(command: list[str], log: Path, marker: str | None = None) -> Iterator[subprocess.Popen]:
    """``command`` in a new session, output to ``log``; ended by its group id, then by pid."""
    with open(log, "wb") as out:
        proc = subprocess.Popen(
            command,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    try:
        yield proc
    finally:
        for sig in (signal.SIGTERM, signal.SIGKILL):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, sig)
            try:
                proc.wait(STOP_TIMEOUT_S)
                break
            except subprocess.TimeoutExpired:
                continue
        if marker is not None and sys.platform.startswith("linux"):
            for pid in _pids_with(marker):  # helpers that left the group
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)


def wait_for(what: str, probe, timeout: float, proc: subprocess.Popen, log: Path):
    """Call ``probe`` until it returns something truthy; fail naming ``what`` and the log."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"{what}: the process ended ({proc.returncode}); log:\n{log.read_text()}")
        with contextlib.suppress(OSError, ValueError):
            value = probe()
            if value:
                return value
        time.sleep(0.25)
    pytest.fail(f"{what}: nothing after {timeout:.0f} s; log:\n{log.read_text(errors='replace')}")


class DevTools:
    """A minimal DevTools-protocol client on one page target (events are skipped)."""

    def __init__(self, ws_url: str) -> None:
        import websocket  # websocket-client

        # Chromium refuses DevTools connections that carry an Origin it does not allow.
        self.ws = websocket.create_connection(ws_url, timeout=CDP_TIMEOUT_S, suppress_origin=True)
        self.next_id = 0

    def call(self, method: str, **params) -> dict:
        self.next_id += 1
        self.ws.send(json.dumps({"id": self.next_id, "method": method, "params": params}))
        while True:
            message = json.loads(self.ws.recv())
            if message.get("id") == self.next_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message["result"]

    def screenshot(self) -> bytes:
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])

    def close(self) -> None:
        self.ws.close()


def http_ok(url: str) -> bool:
    with urllib.request.urlopen(url, timeout=2) as response:
        return response.status == 200


def devtools_page(profile: Path) -> str | None:
    """The page target's websocket URL, once Chromium has written its DevTools port."""
    port = int((profile / "DevToolsActivePort").read_text().split()[0])
    with urllib.request.urlopen(f"http://{HOST}:{port}/json/list", timeout=2) as response:
        targets = json.load(response)
    pages = [t["webSocketDebuggerUrl"] for t in targets if t.get("type") == "page"]
    return pages[0] if pages else None


# ---------------------------------------------------------------------------------------------
# What a rendered layout looks like
# ---------------------------------------------------------------------------------------------


def decode(png: bytes) -> np.ndarray:
    from PIL import Image  # a dependency of rerun-sdk

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def colour_counts(image: np.ndarray) -> dict[str, int]:
    """Pixels near each series colour (and the number of distinct colours, ``distinct``)."""
    px = image.astype(np.int16)
    out = {
        name: int(
            sum(
                (np.abs(px - c).max(axis=-1) <= COLOUR_TOLERANCE).sum()
                for c in SERIES_COLOURS[name]
            )
        )
        for name in SERIES_COLOURS
    }
    packed = (image[..., 0].astype(np.uint32) << 16) | (image[..., 1].astype(np.uint32) << 8)
    out["distinct"] = int(np.unique(packed | image[..., 2]).size)
    return out


def rendered(image: np.ndarray) -> tuple[bool, dict]:
    """Whether ``image`` shows the Overview with data, and the measures it was judged on."""
    width = image.shape[1]
    whole = colour_counts(image)
    plots = colour_counts(image[:, int(PLOTS_COLUMN * width) :])
    left = colour_counts(image[:, : int(LEFT_COLUMN * width)])
    ok = (
        whole["distinct"] >= MIN_DISTINCT_COLOURS
        and all(whole[k] >= n for k, n in MIN_PIXELS.items())
        and plots["estimate"] > 0
        and plots["gnss"] > 0
        and plots["red"] > 0
        and left["estimate"] > 0
    )
    return ok, {"whole": whole, "plots": plots, "left": left}


# ---------------------------------------------------------------------------------------------
# The test
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_recording(synthetic_csv, tmp_path_factory) -> Path:
    profile = load_profile("navigation")
    streams, _ = build_streams(read_telemetry(synthetic_csv), profile, seed=0)
    result = run_filter(streams, profile, FilterConfig(outages=(OUTAGE_WINDOW,)))
    path = tmp_path_factory.mktemp("browser") / "synthetic.rrd"
    rrd.write(result, path)
    return path


def test_web_viewer_renders_the_default_layout(small_recording, tmp_path, record_property):
    pytest.importorskip("websocket", reason="websocket-client (the `test` extra) is missing")
    t0 = time.monotonic()
    web, grpc = free_port(), free_port()
    profile = tmp_path / "chromium-profile"
    profile.mkdir()
    serve = [
        *rerun_command(),
        "--serve-web",
        "--bind",
        HOST,
        "--web-viewer-port",
        str(web),
        "--port",
        str(grpc),
        str(small_recording),
    ]
    browser = [
        CHROMIUM,
        *CHROMIUM_FLAGS,
        f"--user-data-dir={profile}",
        "--remote-debugging-port=0",
        "about:blank",
    ]
    proxy = urllib.parse.quote(f"rerun+http://{HOST}:{grpc}/proxy", safe="")
    url = f"http://{HOST}:{web}/?url={proxy}"
    shot = tmp_path / "viewer.png"
    rerun_log, chromium_log = tmp_path / "rerun.log", tmp_path / "chromium.log"
    with (
        started(serve, rerun_log) as viewer,
        started(browser, chromium_log, marker=str(profile)) as chromium,
    ):
        wait_for(
            "rerun web viewer",
            lambda: http_ok(f"http://{HOST}:{web}/"),
            START_TIMEOUT_S,
            viewer,
            rerun_log,
        )
        ws_url = wait_for(
            "Chromium DevTools",
            lambda: devtools_page(profile),
            START_TIMEOUT_S,
            chromium,
            chromium_log,
        )
        tools = DevTools(ws_url)
        try:
            width, height = VIEWPORT
            tools.call(
                "Emulation.setDeviceMetricsOverride",
                width=width,
                height=height,
                deviceScaleFactor=1,
                mobile=False,
            )
            tools.call("Page.navigate", url=url)
            t_nav = time.monotonic()
            deadline = t_nav + RENDER_TIMEOUT_S
            previous, png, ok, measures = None, b"", False, {}
            while time.monotonic() < deadline:
                time.sleep(POLL_S)
                png = tools.screenshot()
                image = decode(png)
                ok, measures = rendered(image)
                # rendered, and settled: the same pixels twice running
                if ok and previous is not None and np.array_equal(image, previous):
                    break
                previous = image if ok else None
            t_render = time.monotonic() - t_nav
        finally:
            tools.close()
    shot.write_bytes(png)
    if os.environ.get("REPLAY_SCREENSHOT"):
        shutil.copyfile(shot, os.environ["REPLAY_SCREENSHOT"])
    record_property("screenshot", str(shot))
    print(
        f"screenshot: {shot}; rendered after {t_render:.1f} s, total {time.monotonic() - t0:.1f} s"
    )
    assert ok, (
        f"the web viewer did not render the layout within {RENDER_TIMEOUT_S:.0f} s: {measures}; "
        f"thresholds {MIN_PIXELS}, >= {MIN_DISTINCT_COLOURS} colours; screenshot {shot}; "
        f"rerun log {rerun_log}"
    )
    assert viewer.returncode is not None and chromium.returncode is not None
    assert not _pids_with(str(profile)), "Chromium helpers still running"
