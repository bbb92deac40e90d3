"""Benchmark `mastsway tune` (issue 14): slider release to new curves, in headless Chromium.

    python benchmarks/bench_tune.py [--releases 40]

A synthetic QTM recording of the thesis' 11 m / 1000 kg test (6 s window, all
three markers, the Table 7.1 space) is served by the real ``mastsway tune``
process; a page moves the kappa2 slider one step at a time by keyboard (each
step is a release: the slider's ``change`` event) and the page records the
time from the release to the frame after the new curves are drawn.  Two
rhythms: "dwell" waits 0.5 s after each update (the sensitivity strip has
finished), "rapid" releases again as soon as the curves are up (the
sensitivity request of the previous point may still be running).  Reports
medians and 90th percentiles (ms) and the server's share (simulation, J,
f/zeta/A).
"""
from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
SETTLED = "window.tuner && tuner.simCount > 0 && !tuner.inFlight && !tuner.pending"


def percentile(values, q):
    values = sorted(values)
    return values[min(len(values) - 1, int(round(q * (len(values) - 1))))]


def measure(page, releases: int, dwell: float) -> tuple[list[float], list[float]]:
    start = len(page.evaluate("tuner.latencies"))
    servers = []
    page.focus("#range-kappa2")
    for i in range(releases):
        page.keyboard.press("ArrowLeft")               # a new value every time (no memo hit)
        page.wait_for_function(f"{SETTLED} && tuner.latencies.length > {start + i}")
        servers.append(page.evaluate("tuner.lastSim.seconds") * 1000)
        if dwell:
            time.sleep(dwell)
    return page.evaluate("tuner.latencies")[start:], servers


def main() -> None:
    from playwright.sync_api import sync_playwright

    from mastsway.identification.synthetic import synthesize_recording

    ap = argparse.ArgumentParser()
    ap.add_argument("--releases", type=int, default=40)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "m11.tsv"
        synthesize_recording(rec, 11000.0, 1000.0, {"c3": 1.2e9}, params="table-7.2")
        proc = subprocess.Popen([sys.executable, "-m", "mastsway.cli", "tune", str(rec),
                                 "--height", "11000", "--load", "1000", "--params", "table-7.2",
                                 "--markers", "mast_frame,middle_guide,inner_guide",
                                 "--out", str(Path(tmp) / "out")],
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        try:
            url = re.search(r"http://\S+", proc.stdout.readline()).group(0)
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
                page = browser.new_page(viewport={"width": 1400, "height": 1000})
                page.goto(url)
                page.wait_for_function(SETTLED, timeout=60_000)
                measure(page, 5, 0.2)                       # warm-up
                for name, dwell in (("dwell", 0.5), ("rapid", 0.0)):
                    lat, srv = measure(page, args.releases, dwell)
                    print(f"{name:6s} release -> curves: median {statistics.median(lat):6.1f} ms, "
                          f"p90 {percentile(lat, 0.9):6.1f} ms; server median "
                          f"{statistics.median(srv):5.1f} ms ({len(lat)} releases)")
                browser.close()
        finally:
            proc.terminate()
            proc.wait()


if __name__ == "__main__":
    main()
