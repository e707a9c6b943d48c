"""Accuracy of ``measure`` on real spheroid micrographs, and the choice of segmentation method.

Doublets are built from the confocal images of two single tumour spheroids (``tests/analysis/data``; see
``tests/analysis/real_doublets.py``): two copies side by side at centre distances of 0.98 (barely touching)
to 0.6 (well fused) mean diameters, by maximum projection; the truth is the union of the two bodies' hulls.
Sources: the RGB composite (PNG, luminance, ``--pixel-size`` given) and the 4-channel TIFF stack written with
the original resolution tag and read as ``measure`` reads it (no pixel size given: the scale comes from the
file) -- all channels (their maximum) and each channel alone.

Methods compared on a subset (section 2): ``multiscale`` (what ``measure`` does: smoothing raised to the
body's scale, half-level edge), ``otsu-closing`` (nuclei by Otsu's threshold, a 15-pixel closing, holes
filled, largest component) and ``chan-vese`` (morphological Chan-Vese active contour, scikit-image, started
from the Otsu mask of the image smoothed by 4 pixels).

Section 3 measures the truth's own uncertainty (the true neck under equally fair hull definitions: a barely
touching pair's neck moves by up to 11 %); section 4 what ``measure --channel N`` reports for each channel
(checked against all channels together, from section 1's numbers).

Run: ``python validation/morphology/validate_real_images.py`` (about 20 minutes on 2 loaded cores; ``--part truth``
or ``--part report`` alone: a minute); writes ``real_image_accuracy.csv``, ``real_image_methods.csv``,
``real_image_truth.csv`` and ``real_images.md`` here.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from spherofuse.analysis.image import SegmentOptions, measure_image
from spherofuse.analysis.micrograph import read_micrograph

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "analysis"))
import real_doublets as rd  # noqa: E402  (the doublet builder lives with the tests)

HERE = Path(__file__).parent
OVERLAPS = (0.98, 0.95, 0.9, 0.8, 0.7, 0.6)
PAIRS = ((2, 2), (3, 3), (2, 3))


def _errors(length, width, contact, truth, pixel) -> dict:
    t = truth
    return {"length_err_pct": 100 * (length / (pixel * t.length) - 1),
            "width_err_pct": 100 * (width / (pixel * t.width) - 1),
            "neck_err_pct": 100 * (contact / (pixel * t.contact) - 1),
            "true_neck_px": t.contact}


def sources(case: dict, tmp: Path):
    """(name, grey image, µm per pixel, where the scale came from) for every source of a case."""
    yield "png", case["rgb"].astype(float) / 255.0 @ rd.LUMINANCE, rd.PIXEL_UM, "given"
    path = rd.write_stack(tmp / "stack.tif", case["stack"])
    for ch in (None, 0, 1, 2, 3):
        mg = read_micrograph(path, channel=ch)
        yield ("tif-all" if ch is None else f"tif-c{ch}"), mg.frames[0], mg.pixel_size, mg.pixel_size_source


def accuracy_table() -> pd.DataFrame:
    rows = []
    cases = [(f"single {n}", None, rd.single(n)) for n in (2, 3)]
    cases += [(f"doublet {a}+{b}", f, rd.doublet(a, b, f)) for a, b in PAIRS for f in OVERLAPS]
    with tempfile.TemporaryDirectory() as tmp:
        for name, overlap, case in cases:
            for src, img, pixel, scale_src in sources(case, Path(tmp)):
                t0 = time.perf_counter()
                res = measure_image(img, pixel)
                m = res.measures
                row = {"case": name, "overlap": overlap, "source": src, "pixel_size_source": scale_src,
                       "pixel_size_um": pixel, "smooth_px": res.diagnostics["smooth_px"],
                       "has_waist": m.has_waist, "seconds": time.perf_counter() - t0}
                row.update(_errors(m.length, m.width, m.contact, case["truth"], pixel))
                rows.append(row)
                print(name, overlap, src, {k: round(v, 2) for k, v in row.items() if k.endswith("pct")},
                      flush=True)
    return pd.DataFrame(rows)


def _mask_measures(mask: np.ndarray):
    from skimage import measure

    labels = measure.label(mask)
    areas = np.bincount(labels.ravel())
    areas[0] = 0
    from scipy import ndimage as ndi
    body = ndi.binary_fill_holes(labels == int(areas.argmax()))
    return rd.truth(body)


def method_table() -> pd.DataFrame:
    from scipy import ndimage as ndi
    from skimage import morphology
    from skimage.filters import gaussian, threshold_otsu
    from skimage.segmentation import morphological_chan_vese

    rows = []
    cases = [("single 3", None, rd.single(3)), ("doublet 3+3", 0.8, rd.doublet(3, 3, 0.8)),
             ("doublet 2+2", 0.9, rd.doublet(2, 2, 0.9))]
    for name, overlap, case in cases:
        for src in ("png",):
            img = (case["rgb"].astype(float) / 255.0 @ rd.LUMINANCE if src == "png"
                   else case["stack"].max(axis=0) / 255.0)
            for method in ("multiscale", "otsu-closing", "chan-vese"):
                t0 = time.perf_counter()
                if method == "multiscale":
                    m = measure_image(img, 1.0, SegmentOptions()).measures
                elif method == "otsu-closing":
                    g = gaussian(img, 1.0)
                    nuclei = g > threshold_otsu(g)
                    m = _mask_measures(ndi.binary_closing(np.pad(nuclei, 20), morphology.disk(15))[20:-20, 20:-20])
                else:
                    g = gaussian(img, 4.0)
                    init = ndi.binary_fill_holes(g > threshold_otsu(g))
                    m = _mask_measures(morphological_chan_vese(g, 150, init_level_set=init, smoothing=3)
                                       .astype(bool))
                row = {"case": name, "overlap": overlap, "source": src, "method": method,
                       "has_waist": m.has_waist, "seconds": time.perf_counter() - t0}
                row.update(_errors(m.length, m.width, m.contact, case["truth"], 1.0))
                rows.append(row)
                print(name, overlap, src, method, {k: round(v, 2) for k, v in row.items() if k.endswith("pct")},
                      flush=True)
    return pd.DataFrame(rows)


def _alt_hull(stack: np.ndarray, otsu_factor: float = 1.0, closing_px: int = 15) -> np.ndarray:
    """:func:`real_doublets.hull_mask` with another threshold (``otsu_factor`` x Otsu) or closing radius."""
    from scipy import ndimage as ndi
    from skimage import measure, morphology
    from skimage.filters import threshold_otsu

    mx = stack.max(axis=0).astype(float)
    nuclei = mx > otsu_factor * threshold_otsu(mx)
    body = ndi.binary_closing(np.pad(nuclei, 20), structure=morphology.disk(closing_px))[20:-20, 20:-20]
    labels = measure.label(body)
    areas = np.bincount(labels.ravel())
    areas[0] = 0
    return morphology.convex_hull_image(nuclei & (labels == int(areas.argmax())))


def truth_table() -> pd.DataFrame:
    """How much the true neck moves under equally fair definitions of the bodies' hulls (same doublet image).

    The doublets are placed as ``real_doublets.doublet`` places them (from the standard hulls); only the hull
    of each body is redefined: Otsu's threshold x 0.8 or x 1.25, the closing that joins rim cells 8 or 25
    pixels instead of 15.
    """
    rows = []
    variants = {"otsu x0.8": {"otsu_factor": 0.8}, "otsu x1.25": {"otsu_factor": 1.25},
                "closing 8 px": {"closing_px": 8}, "closing 25 px": {"closing_px": 25}}
    for a, b in PAIRS:
        (sa, _), (sb, _) = rd.load(a), rd.load(b)
        shape = (max(sa.shape[1], sb.shape[1]), max(sa.shape[2], sb.shape[2]))
        ma, mb = rd._common(rd.hull_mask(sa), shape), rd._common(rd.hull_mask(sb), shape)
        alt = {k: (rd._common(_alt_hull(sa, **kw), shape), rd._common(_alt_hull(sb, **kw), shape))
               for k, kw in variants.items()}
        ca, cb = np.nonzero(ma.any(axis=0))[0], np.nonzero(mb.any(axis=0))[0]
        diameter = 0.5 * (2 * np.sqrt(ma.sum() / np.pi) + 2 * np.sqrt(mb.sum() / np.pi))
        for f in OVERLAPS:
            shift = int(round(0.5 * (ca.min() + ca.max()) + f * diameter - 0.5 * (cb.min() + cb.max())))
            width = shape[1] + shift
            t0 = rd.truth(rd._place(ma, 0, width) | rd._place(mb, shift, width))
            for name, (xa, xb) in alt.items():
                t1 = rd.truth(rd._place(xa, 0, width) | rd._place(xb, shift, width))
                rows.append({"pair": f"{a}+{b}", "overlap": f, "variant": name, "true_neck_px": t0.contact,
                             "neck_change_pct": 100 * (t1.contact / t0.contact - 1),
                             "width_change_pct": 100 * (t1.width / t0.width - 1)})
        print("truth", a, b, flush=True)
    return pd.DataFrame(rows)


def channel_check_table(acc: pd.DataFrame) -> pd.DataFrame:
    """What ``measure --channel N`` reports: each channel's outline against all channels' (the rule of
    ``spherofuse.analysis.cli._channel_check``: length or width off by more than 5 %, or a neck in only one),
    from the accuracy table (both were measured on the same doublet)."""
    from spherofuse.analysis.cli import CHANNEL_TOLERANCE

    ref = acc[acc["source"] == "tif-all"].set_index(["case", "overlap"])
    rows = []
    for src in ("tif-c0", "tif-c1", "tif-c2", "tif-c3"):
        c = acc[acc["source"] == src].set_index(["case", "overlap"]).loc[ref.index]
        dl = (1 + c["length_err_pct"] / 100) / (1 + ref["length_err_pct"] / 100) - 1
        dw = (1 + c["width_err_pct"] / 100) / (1 + ref["width_err_pct"] / 100) - 1
        flagged = (np.maximum(dl.abs(), dw.abs()) > CHANNEL_TOLERANCE) | (c["has_waist"] != ref["has_waist"])
        bad = (c["length_err_pct"].abs() > 5) | (c["width_err_pct"].abs() > 5)
        rows.append({"channel": src, "cases": len(c), "off_by_over_5pct": int(bad.sum()),
                     "flagged": int(flagged.sum()), "off_but_ok": int((bad & ~flagged).sum()),
                     "within_but_flagged": int((~bad & flagged).sum())})
    return pd.DataFrame(rows)


def _md(df: pd.DataFrame) -> list[str]:
    cols = list(df.columns)
    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        out.append("| " + " | ".join(f"{v:.3g}" if isinstance(v, float) else str(v) for v in r) + " |")
    return out


def main() -> None:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", default="all", choices=("all", "accuracy", "methods", "truth", "report"),
                    help="recompute this part only (the report is written from both CSV files)")
    args = ap.parse_args()
    t0 = time.time()
    if args.part in ("all", "accuracy"):
        accuracy_table().to_csv(HERE / "real_image_accuracy.csv", index=False, float_format="%.4f")
    if args.part in ("all", "methods"):
        method_table().to_csv(HERE / "real_image_methods.csv", index=False, float_format="%.4f")
    if args.part in ("all", "truth"):
        truth_table().to_csv(HERE / "real_image_truth.csv", index=False, float_format="%.4f")
    acc = pd.read_csv(HERE / "real_image_accuracy.csv")
    met = pd.read_csv(HERE / "real_image_methods.csv")
    out = ["# Real micrographs (generated by validate_real_images.py)", "",
           "Truth: the bodies' hulls (see `tests/analysis/real_doublets.py`).  Errors in % of the truth; "
           "`tif-*` read from a 4-channel TIFF without a pixel size given (scale from its resolution tag).", "",
           "## 1. `measure` on real doublets and singles: largest |error| % over the three pairs (2+2, 3+3, 2+3)",
           ""]
    acc["kind"] = np.where(acc["overlap"].isna(), "single", "doublet")
    g = acc.assign(overlap=acc["overlap"].fillna(1.0)).groupby(["kind", "overlap", "source"], sort=False)
    summ = g.agg(length=("length_err_pct", lambda s: s.abs().max()), width=("width_err_pct", lambda s: s.abs().max()),
                 neck=("neck_err_pct", lambda s: s.abs().max()), waist=("has_waist", "sum"),
                 smooth_px=("smooth_px", "max"), seconds=("seconds", "mean")).reset_index()
    summ.loc[summ["kind"] == "single", "neck"] = np.nan
    out += _md(summ)
    out += ["", "Singles: `waist` counts those measured with a neck (a single body should have none); "
            "`overlap` is the centre distance over the mean diameter (1.0 for singles).", "",
            "## 2. Segmentation methods on the RGB composites (single 3; doublets 3+3 at 0.8 and 2+2 at 0.9)",
            "", "`waist`: a neck was found (wrong for the single body); `seconds` on 2 shared, loaded cores.", ""]
    ms = met[["case", "overlap", "method", "length_err_pct", "width_err_pct", "neck_err_pct", "has_waist",
              "seconds"]].copy()
    ms.loc[ms["overlap"].isna(), "neck_err_pct"] = np.nan
    out += _md(ms)
    tr = pd.read_csv(HERE / "real_image_truth.csv")
    out += ["", "## 3. The truth's own uncertainty: the true neck under equally fair hull definitions", "",
            "Largest |change| % of the true neck (and of the true width) over the three pairs, when each body's "
            "hull is drawn with Otsu's threshold x 0.8 or x 1.25, or rim cells joined by an 8- or 25-pixel closing "
            "instead of 15 (the same doublet image).", ""]
    ts = tr.groupby(["overlap", "variant"], sort=False).agg(
        true_neck_px=("true_neck_px", "min"), neck_change=("neck_change_pct", lambda v: v.abs().max()),
        width_change=("width_change_pct", lambda v: v.abs().max())).reset_index()
    out += _md(ts)
    out += ["", "## 4. `--channel N` checked against all channels (a sparse channel is not ok)", "",
            "Per channel over the 20 cases of section 1: how many are off by more than 5 % in length or width "
            "(against the truth), how many `measure` flags (status not ok), and the misses both ways.", ""]
    out += _md(channel_check_table(acc))
    out += ["", f"(recomputed here: {args.part}, in {time.time() - t0:.0f} s; the accuracy part takes about 10 "
            "minutes on the loaded 2-core machine)", ""]
    (HERE / "real_images.md").write_text("\n".join(out), encoding="utf-8")


if __name__ == "__main__":
    main()
