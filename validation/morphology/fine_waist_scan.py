"""The neck of barely touching real doublets re-traced at a finer smoothing inside the waist (a scan, not adopted).

``measure`` traces a textured body at the body's scale (Gaussian sigma of 2.5-3.5 % of its size, 16-18 px on the
shared micrographs), which fills the narrow cusp of a barely touching doublet.  This scan keeps that outline
away from the neck and, within ``WINDOW`` x width of the neck along the axis, replaces it by the half level of
the same image smoothed by ``frac`` x sigma (same background surface and object level as the coarse trace,
and never outside the coarse outline: the minimum of the two normalised fields), then measures the neck
without and with the circle-fit blur correction (blur = the finer sigma).  Cases: the pairs 2+2, 3+3, 2+3 at
centre distance / diameter 0.98 and 0.95, the PNG composite (luminance) and the 4-channel stack (maximum
over the channels, as ``measure`` reads it); truth as in ``tests/analysis/real_doublets.py``.

Run: ``python validation/morphology/fine_waist_scan.py`` (a few minutes on 2 loaded cores); writes
``fine_waist_scan.csv`` and ``fine_waist_scan.md`` here.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import ndimage as ndi
from skimage import measure, morphology
from skimage.filters import gaussian

from spherofuse.analysis.image import _erode_cross, _fit_surface, _signed_area, measure_image
from spherofuse.analysis.outline import measure_outline

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "analysis"))
import real_doublets as rd  # noqa: E402  (the doublet builder lives with the tests)

HERE = Path(__file__).parent
PAIRS = ((2, 2), (3, 3), (2, 3))
OVERLAPS = (0.98, 0.95)
FRACS = (1.0, 0.5, 1 / 3, 0.25, 0.18, 0.125, 0.0625)
WINDOW = 0.1


def _outer_outlines(field: np.ndarray) -> list[np.ndarray]:
    """Closed outer outlines (row, col) of the 0.5 level of ``field``, holes and specks left out."""
    cs = [c - 1.0 for c in measure.find_contours(np.pad(field, 1), 0.5)]
    cs = [c for c in cs if len(c) >= 8 and np.allclose(c[0], c[-1]) and _signed_area(c) > 0]
    big = max(_signed_area(c) for c in cs)
    return [c for c in cs if _signed_area(c) >= 0.05 * big]


def _measure(cs: list[np.ndarray], blur: float | None):
    return measure_outline([c[:, ::-1].copy() for c in cs], 1.0, edge_blur_px=blur)


def scan_case(img: np.ndarray) -> list[dict]:
    """Neck (pixels) of one image at every fraction of FRACS, without and with the blur correction."""
    res = measure_image(img, 1.0)
    diag = res.diagnostics
    sig, B, obj = diag["smooth_px"], diag["background"], diag["mask"]
    # the object's level as segment() fits it: a band just inside the coarse object's edge
    gs = gaussian(img, sig, preserve_range=True)
    outer = ndi.binary_erosion(obj, structure=morphology.disk(max(3, int(round(1.5 * sig)))))
    inner = outer & ~_erode_cross(outer, max(6, int(round(3 * sig))))
    F = _fit_surface(gs - B, inner, degree=1)
    coarse = (gs - B) / F
    m0 = _measure(res.contours, None)
    geo = m0.geometry
    rr, cc = np.mgrid[:img.shape[0], :img.shape[1]]
    s = (cc - geo["centroid"][0]) * geo["axis"][0] + (rr - geo["centroid"][1]) * geo["axis"][1] - geo["neck_s"]
    window = np.abs(s) < WINDOW * m0.width
    rows = [{"frac": 1.0, "deblur": True, "neck_px": res.measures.contact, "smooth_px": sig}]
    for frac in FRACS:
        fine = (gaussian(img, frac * sig, preserve_range=True) - B) / F
        field = np.where(window, np.minimum(fine, coarse), coarse)
        lab = measure.label(field > 0.5)
        areas = np.bincount(lab.ravel())
        areas[0] = 0
        body = ndi.binary_fill_holes(lab == areas.argmax())       # interior gaps between nuclei are no edge
        field = np.where(body, np.maximum(field, 0.5001), np.minimum(field, 0.4999))
        cs = _outer_outlines(field)
        rows.append({"frac": frac, "deblur": False, "neck_px": _measure(cs, None).contact, "smooth_px": sig})
        if frac < 1.0:
            rows.append({"frac": frac, "deblur": True, "neck_px": _measure(cs, frac * sig).contact,
                         "smooth_px": sig})
    return rows


def main() -> None:
    rows = []
    for a, b in PAIRS:
        for f in OVERLAPS:
            d = rd.doublet(a, b, f)
            for src, img in (("png", d["rgb"].astype(float) / 255.0 @ rd.LUMINANCE),
                             ("tif-all", d["stack"].max(axis=0) / 255.0)):
                for r in scan_case(img):
                    r.update(pair=f"{a}+{b}", overlap=f, source=src,
                             neck_err_pct=100 * (r["neck_px"] / d["truth"].contact - 1))
                    rows.append(r)
                print(a, b, f, src, flush=True)
    df = pd.DataFrame(rows)
    df.to_csv(HERE / "fine_waist_scan.csv", index=False, float_format="%.4f")
    df["case"] = df["pair"] + " " + df["overlap"].astype(str) + " " + df["source"]
    tab = df.pivot_table(index=["frac", "deblur"], columns="case", values="neck_err_pct", sort=False)
    tab["max |err|"] = tab.abs().max(axis=1)
    out = ["# Neck of barely touching doublets re-traced at a finer smoothing in the waist "
           "(generated by fine_waist_scan.py)", "",
           f"Neck error % of the truth; `frac`: the waist's smoothing over the body's (frac 1, deblur True: what "
           f"`measure` reports); waist window +-{WINDOW} x width along the axis.", "",
           "| frac | deblur | " + " | ".join(tab.columns) + " |", "|" + "---|" * (len(tab.columns) + 2)]
    for (frac, deblur), r in tab.iterrows():
        out.append(f"| {frac:.3g} | {deblur} | " + " | ".join(f"{v:+.1f}" for v in r) + " |")
    (HERE / "fine_waist_scan.md").write_text("\n".join(out) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
