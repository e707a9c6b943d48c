"""The report page and the live viewer in headless Chromium: they load with no console error and show the
3D view and the plots.

Chromium comes from Debian's ``chromium`` package (or any Chrome on PATH).  ``make test`` installs it when it is
missing and it runs as root with apt-get (this project's machines and CI), saying so on screen (see the Makefile's
``browser`` target and the README); the tests themselves never install anything.  Where there is no browser
they are skipped, saying why.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from spherofuse.viz.report import write_report

NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def _find():
    for name in NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.fixture(scope="session")
def chromium():
    path = _find()
    if path is None:
        pytest.skip(
            "headless Chromium not on PATH; `make test` installs Debian's chromium package as root "
            "(or: apt-get install chromium)"
        )
    return path


def run_chromium(binary, url, *, dump=True, screenshot=None, budget_ms=3000, size="1280,900"):
    args = [
        binary,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        "--mute-audio",
        "--no-first-run",
        "--disable-extensions",
        f"--window-size={size}",
        f"--virtual-time-budget={budget_ms}",
        "--enable-logging=stderr",
        "--v=0",
    ]
    if screenshot:
        args.append(f"--screenshot={screenshot}")
    elif dump:
        args.append("--dump-dom")
    r = subprocess.run(
        args + [url],
        capture_output=True,
        timeout=90,
        text=True,
        env=dict(os.environ, HOME=os.environ.get("HOME", "/tmp")),
    )
    console = [ln for ln in r.stderr.splitlines() if "CONSOLE" in ln]
    return r.stdout, console


def page_status(dom: str) -> dict:
    m = re.search(r'<pre id="sf-status">(.*?)</pre>', dom, re.S)
    assert m, "no status element in the page"
    return json.loads(m.group(1).replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&"))


@pytest.fixture(scope="module")
def report_page(viz_run, tmp_path_factory):
    return write_report(viz_run, tmp_path_factory.mktemp("browser") / "report.html")


def test_report_loads_without_errors_draws_and_follows_the_address(chromium, report_page):
    dom, console = run_chromium(chromium, report_page.as_uri() + "#frame=9&field=density&surfaces=1")
    st = page_status(dom)
    assert st["errors"] == [] and not [c for c in console if "Uncaught" in c or "rror" in c], (st, console)
    assert st["ready"] and st["framesDrawn"] >= 1 and st["frames"] == 12 and st["meshes"] == 3
    assert st["plots"] == 4  # metrics.csv: com distance, kinetic energy, density, |J-1|
    assert 'class="sf-slider"' in dom and "sf-plot-canvas" in dom
    # the controls took the address's settings: frame 9, coloured by density, surface of frame 8 shown
    assert st["frame"] == 9 and st["field"] == "density" and st["surfacesShown"] == 8


def test_report_screenshot_shows_red_and_green(chromium, report_page, tmp_path):
    from PIL import Image

    shot = tmp_path / "shot.png"
    run_chromium(chromium, report_page.as_uri() + "#surfaces=0&camera=side", screenshot=str(shot))
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)[:700]  # header + 3D view, no plots
    red = (img[..., 0] > img[..., 1] + 80) & (img[..., 0] > img[..., 2] + 80)
    green = (img[..., 1] > img[..., 0] + 50) & (img[..., 1] > img[..., 2] + 40)
    assert red.sum() > 2000 and green.sum() > 2000
    cols = np.nonzero(red.any(axis=0))[0].mean(), np.nonzero(green.any(axis=0))[0].mean()
    assert cols[0] < cols[1]  # side view: spheroid 0 (red) on the left


def test_broken_page_is_detected(chromium, report_page, tmp_path):
    # the checks above can fail: a page whose data does not parse reports the error
    bad = tmp_path / "bad.html"
    bad.write_text(
        report_page.read_text(encoding="utf-8").replace('id="sf-data">{', 'id="sf-data">{x'), encoding="utf-8"
    )
    dom, console = run_chromium(chromium, bad.as_uri(), budget_ms=2000)
    assert page_status(dom)["errors"] and any("Uncaught" in c for c in console)


def test_live_viewer_page(chromium, tmp_path):
    from spherofuse.viz.view import make_state, start_server

    fake = Path(__file__).with_name("viz_fake_run.py")
    scen = tmp_path / "s.toml"
    scen.write_text('[materials.cells]\nmodel = "solid"\nyoungs_modulus = 2.0\n\n[[spheroids]]\n'
                    'centre = [0.0, 0.0, 0.0]\nradius = 1.0\nmaterial = "cells"\n')  # valid: the viewer checks it
    state = make_state(
        scen,
        out=tmp_path / "ws",
        run_command=lambda s, o: [sys.executable, str(fake), str(s), "--out", str(o), "8", "0.02"],
    )
    srv = start_server(state, 0)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        t0 = time.monotonic()
        while state.process.poll() is None and time.monotonic() - t0 < 30:
            time.sleep(0.1)
        dom, console = run_chromium(chromium, f"http://127.0.0.1:{srv.server_address[1]}/", budget_ms=3000)
        st = page_status(dom)
        assert st["errors"] == [] and st["ready"] and st["frames"] == 8 and st["framesDrawn"] >= 1, st
        assert "youngs_modulus" in dom and "finished: 8 frames" in dom
    finally:
        srv.shutdown()
        srv.server_close()
        state.stop_run()


def test_nearly_constant_series_are_drawn(chromium, viz_run, tmp_path):
    # a series varying only in its last bit (0.7116865880426915 vs ...17) once made the tick loop run away
    # ("RangeError: Invalid array length") and left every plot but the first blank; constant ones too
    import pandas as pd

    run = tmp_path / "run"
    shutil.copytree(viz_run, run)
    met = pd.read_csv(run / "metrics.csv")
    tiny = np.where(np.arange(len(met)) % 2, 0.7116865880426915, 0.7116865880426917)
    for col in met.columns:
        if col not in ("frame", "step", "time", "time_h"):
            met[col] = 3.0 if col == "max_abs_J_minus_1" else tiny
    met.to_csv(run / "metrics.csv", index=False, float_format="%.17g")
    page = write_report(run, tmp_path / "report.html")
    dom, console = run_chromium(chromium, page.as_uri())
    st = page_status(dom)
    assert st["errors"] == [] and not [c for c in console if "Uncaught" in c or "rror" in c], (st, console)
    assert st["ready"] and st["plots"] == 4 and dom.count("sf-plot-canvas") >= 4
