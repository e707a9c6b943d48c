"""Microscope-image measurement: accuracy on synthetic images, file formats, bad input, batches."""

from __future__ import annotations

from pathlib import Path

import analysis_synth as sy
import numpy as np
import pandas as pd
import pytest

from spherofuse.analysis.image import NoDoublet, SegmentOptions, measure_image, read_image
from spherofuse.cli import main
from spherofuse.errors import InputError

# Blur (PSF sigma 1.5 px + 1 px smoothing), 3 % noise, 30 % uneven illumination, 40 clutter items: measured
# errors below 0.3 % (length, width) and 1.7 % (neck, after the blur correction) for 30-75 deg; the issue
# asks for 3 %.
TOL = 0.03
CASES = [("brightfield", 30.0, 8, 1), ("fluorescence", 30.0, 16, 2), ("brightfield", 45.0, 16, 3),
         ("fluorescence", 55.0, 8, 4), ("brightfield", 65.0, 8, 5), ("fluorescence", 75.0, 16, 6)]


@pytest.mark.parametrize("kind,theta,bits,seed", CASES)
def test_synthetic_microscope_images(kind, theta, bits, seed):
    img, truth = sy.microscope_image(90.0, theta, kind=kind, bits=bits, seed=seed, angle_deg=23.0 * seed)
    res = measure_image(img / (2 ** bits - 1), 0.5, SegmentOptions())
    m = res.measures
    assert res.diagnostics["polarity"] == ("dark" if kind == "brightfield" else "bright")
    assert abs(m.length / (0.5 * truth["length"]) - 1) < TOL
    assert abs(m.width / (0.5 * truth["width"]) - 1) < TOL
    assert abs(m.contact / (0.5 * truth["contact"]) - 1) < TOL
    exact = sy.truth(0.5 * 90.0, theta)          # body of revolution: measured within 0.8 %
    assert abs(m.volume_of_revolution / exact["volume"] - 1) < TOL
    assert abs(m.area_of_revolution / exact["area"] - 1) < TOL


def test_no_doublet_cases():
    rng = np.random.default_rng(0)
    noise = np.clip(0.5 + rng.normal(0, 0.02, (200, 240)), 0, 1)
    with pytest.raises(NoDoublet, match="no doublet found"):
        measure_image(noise, 1.0)
    with pytest.raises(NoDoublet, match="uniform"):
        measure_image(np.full((100, 100), 0.3), 1.0)
    img, _ = sy.microscope_image(90.0, 45.0, shape=(300, 400), angle_deg=0.0, seed=1)
    with pytest.raises(NoDoublet, match="border"):
        measure_image(img[:, :150] / 255.0, 1.0)
    small, _ = sy.microscope_image(5.0, 45.0, shape=(200, 200), clutter=0, seed=1)
    with pytest.raises(NoDoublet, match="no doublet found"):
        measure_image(small / 255.0, 1.0)


def test_read_image_formats(tmp_path):
    import imageio.v3 as iio
    import tifffile

    img, _ = sy.microscope_image(60.0, 45.0, shape=(240, 320), bits=16, seed=2)
    tifffile.imwrite(tmp_path / "a.tif", img)
    rgb = np.repeat((img // 257).astype(np.uint8)[..., None], 3, axis=2)
    iio.imwrite(tmp_path / "b.png", rgb)
    a, b = read_image(tmp_path / "a.tif"), read_image(tmp_path / "b.png")
    assert a.shape == b.shape == (240, 320)
    assert abs(a.mean() - b.mean()) < 0.01 and 0 <= a.min() and a.max() <= 1
    assert read_image(tmp_path / "b.png", channel=1).shape == (240, 320)
    (tmp_path / "c.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    with pytest.raises(InputError, match="c.png: could not be read"):
        read_image(tmp_path / "c.png")
    stack = np.zeros((5, 50, 50), np.uint8)
    stack[3, 10:20, 10:20] = 255
    tifffile.imwrite(tmp_path / "stack.tif", stack)
    assert read_image(tmp_path / "stack.tif").max() == 1.0                  # pages are channels: their maximum
    assert read_image(tmp_path / "stack.tif", channel=2).max() == 0.0
    with pytest.raises(InputError, match="holds 5 planes"):
        read_image(tmp_path / "stack.tif", pages="planes")
    assert read_image(tmp_path / "stack.tif", pages="planes", project="max").max() == 1.0


def test_measure_batch_cli(tmp_path, capsys):
    import imageio.v3 as iio
    import tifffile

    folder = tmp_path / "images"
    folder.mkdir()
    truths = {}
    for name, kind, theta, bits in (("bf.png", "brightfield", 40.0, 8), ("fl.tif", "fluorescence", 60.0, 16),
                                    ("bf.jpg", "brightfield", 50.0, 8)):
        img, t = sy.microscope_image(80.0, theta, kind=kind, bits=bits, shape=(330, 460), seed=int(theta))
        if name.endswith(".tif"):
            tifffile.imwrite(folder / name, img)
        elif name.endswith(".jpg"):
            iio.imwrite(folder / name, img, quality=95)
        else:
            iio.imwrite(folder / name, img)
        truths[name] = t
    iio.imwrite(folder / "blank.png", np.full((120, 120), 200, np.uint8))
    (folder / "notes.txt").write_text("ignored: not an image suffix")
    (folder / "corrupt.tif").write_bytes(b"II*\x00 not really a tiff")
    out = tmp_path / "out"
    # a bad file stops the batch before any work: one line naming it, nothing written
    rc = main(["measure", str(folder), "--pixel-size", "0.8", "--out", str(out), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "corrupt.tif" in err[0] and not out.exists()
    (folder / "corrupt.tif").unlink()
    assert main(["measure", str(folder), "--pixel-size", "0.8", "--out", str(out), "-q"]) == 0
    df = pd.read_csv(out / "measurements.csv")
    assert len(df) == 4
    st = dict(zip(df["file"].map(lambda p: p.split("/")[-1]), df["status"], strict=True))
    assert st["blank.png"].startswith("no doublet found")
    assert set(df["pixel_size_source"]) == {"option"} and set(df["time_source"]) == {"none"}
    for name, t in truths.items():
        row = df[df["file"].str.endswith(name)].iloc[0]
        assert row["status"] == "ok"
        for col, key in (("doublet_length_um", "length"), ("doublet_width_um", "width"),
                         ("contact_length_um", "contact")):
            assert abs(row[col] / (0.8 * t[key]) - 1) < TOL, (name, col)
        ov = out / row["overlay"]
        assert ov.exists() and ov.stat().st_size > 5000
        assert iio.imread(ov).std() > 0
    # existing results are kept unless --force
    assert main(["measure", str(folder / "bf.png"), "--pixel-size", "0.8", "--out", str(out), "-q"]) == 2
    assert main(["measure", str(folder / "bf.png"), "--pixel-size", "0.8", "--out", str(out), "--force",
                 "-q"]) == 0
    assert len(pd.read_csv(out / "measurements.csv")) == 1


def test_measure_bad_input_one_line(tmp_path, capsys):
    bad = tmp_path / "x.png"
    bad.write_bytes(b"nothing")
    assert main(["measure", str(bad), "--pixel-size", "1", "--out", str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "x.png" in err[0] and "cannot identify the file as an image" in err[0]
    assert main(["measure", str(bad), "--pixel-size", "-1", "--out", str(tmp_path / "o2")]) == 2
    assert "--pixel-size" in capsys.readouterr().err
    assert main(["measure", str(tmp_path / "missing.png"), "--pixel-size", "1", "--out", str(tmp_path / "o3")]) == 2
    assert "not found" in capsys.readouterr().err


def test_object_split_at_half_level_keeps_both_parts():
    from spherofuse.analysis.image import SILHOUETTE_OPTIONS

    # two discs (radius 40 px, 6 px apart) joined by a faint bridge (0.3 < 0.5): one object, two outlines
    Y, X = np.mgrid[0:120, 0:220].astype(float)
    img = np.zeros((120, 220))
    for cx in (63.0, 149.0):
        img = np.maximum(img, np.clip(40.5 - np.hypot(X - cx, Y - 60.0), 0, 1))
    img[58:62, 100:113] = np.maximum(img[58:62, 100:113], 0.3)
    m = measure_image(img, 1.0, SILHOUETTE_OPTIONS).measures
    assert m.length == pytest.approx(166.0, abs=0.5) and m.width == pytest.approx(80.0, abs=0.5)
    assert m.contact == 0.0 and m.fusion_class == "none"


def _discs(centres, radius=60.0, shape=(240, 480), seed=0):
    """Noisy bright discs of ``radius`` px at the (x, y) ``centres`` (grey levels 0.1 and 0.9)."""
    Y, X = np.mgrid[0:shape[0], 0:shape[1]].astype(float)
    inside = np.zeros(shape, bool)
    for cx, cy in centres:
        inside |= np.hypot(X - cx, Y - cy) < radius
    return np.clip(0.1 + 0.8 * inside + np.random.default_rng(seed).normal(0, 0.02, shape), 0, 1)


def test_fused_doublet_beside_a_third_body_keeps_its_own_neck():
    # a fused doublet (radius 60 px, centres 100 px apart: neck 2 sqrt(60² - 50²) = 66.3 px, length 220 px) and a
    # third disc 10 px from it: the third body must not join the doublet (its waist would be the gap, contact 0)
    img = _discs([(120, 120), (220, 120), (350, 120)])
    res = measure_image(img, 0.5)
    m = res.measures
    assert m.has_waist and res.diagnostics["n_objects"] == 1 and res.diagnostics["other_bodies"] == 1
    assert m.length == pytest.approx(110.0, rel=0.02)
    assert m.contact == pytest.approx(0.5 * 2 * np.sqrt(60.0**2 - 50.0**2), rel=0.05)
    assert m.sin2_theta == pytest.approx((np.sqrt(60.0**2 - 50.0**2) / 60.0) ** 2, rel=0.1)
    # two round spheroids not yet in contact still form one doublet with contact 0
    pair = measure_image(_discs([(150, 120), (280, 120)]), 0.5)
    assert pair.diagnostics["n_objects"] == 2 and pair.measures.contact == 0.0
    assert pair.measures.length == pytest.approx(0.5 * 250, rel=0.02)


def test_two_sampled_spheres_apart_are_two_spheroids_not_a_doublet_and_a_third_body():
    # the silhouettes of two sampled spheres 0.1 apart (the demo's frame 0): each outline is bumpy (a shallow
    # "waist"), which must not make the first a fused doublet and the second a third body (read: complete)
    from spherofuse.analysis.morphology import AnalyzeOptions, silhouette_measures
    from spherofuse.geometry import sample_sphere

    rng = np.random.default_rng(1)
    pts = np.vstack([sample_sphere(1.0, 100, 0.0, rng)[0] + [c, 0.0, 0.0] for c in (-1.05, 1.05)])
    opts = AnalyzeOptions()
    m = silhouette_measures(pts, 0.16, opts.view, opts.silhouette_pixels, opts.thresholds)  # analyze's settings
    assert m["contact"] == 0.0 and m["fusion_class"] == "none"
    assert m["length"] == pytest.approx(np.ptp(pts[:, 0]) + 2 * 0.16, rel=0.01)


def test_series_frames_in_natural_order(tmp_path):
    # f2 before f10 (numbers as numbers), for a folder and for files given in another order
    import imageio.v3 as iio

    folder = tmp_path / "frames"
    folder.mkdir()
    for k in (0, 1, 2, 10):
        iio.imwrite(folder / f"f{k}.png", (255 * _discs([(150, 120), (250 + 3 * k, 120)])).astype(np.uint8))
    for inputs, name in (([str(folder)], "a"), ([str(folder / f"f{k}.png") for k in (10, 2, 1, 0)], "b")):
        out = tmp_path / name
        assert main(["measure", *inputs, "--series", "--pixel-size", "1", "--interval", "0.5", "--no-overlays",
                     "--out", str(out), "-q"]) == 0
        df = pd.read_csv(out / "measurements.csv")
        assert [Path(f).name for f in df["file"]] == ["f0.png", "f1.png", "f2.png", "f10.png"]
        assert df["time_h"].tolist() == [0.0, 0.5, 1.0, 1.5]


def test_a_file_given_twice_is_measured_once(tmp_path):
    import imageio.v3 as iio

    iio.imwrite(tmp_path / "a.png", (255 * _discs([(150, 120), (250, 120)])).astype(np.uint8))
    out = tmp_path / "out"
    assert main(["measure", str(tmp_path / "a.png"), str(tmp_path), str(tmp_path / "." / "a.png"),
                 "--pixel-size", "1", "--no-overlays", "--out", str(out), "-q"]) == 0
    assert len(pd.read_csv(out / "measurements.csv")) == 1


def test_island_in_a_dark_core_is_not_part_of_the_outline():
    from spherofuse.analysis.image import SILHOUETTE_OPTIONS, segment

    # a bright disc (radius 60 px) with a dark core (radius 30 px) holding a bright island (radius 12 px): the
    # island's outline is positive like the body's, but lies inside it; counted, it would add pi 12² (4 %) to
    # the area and read as a ragged outline
    Y, X = np.mgrid[0:160, 0:160].astype(float)
    r = np.hypot(X - 80.0, Y - 80.0)
    img = np.clip(60.5 - r, 0, 1) - np.clip(30.5 - r, 0, 1) + np.clip(12.5 - r, 0, 1)
    contours, _ = segment(img, SILHOUETTE_OPTIONS)
    assert len(contours) == 1
    m = measure_image(img, 1.0, SILHOUETTE_OPTIONS).measures
    assert m.projected_area == pytest.approx(np.pi * 60.0 ** 2, rel=0.005)
    assert not m.has_waist


def _measured_row(tmp_path, name, *extra):
    out = tmp_path / f"out_{name}"
    assert main(["measure", str(tmp_path / name), "--no-overlays", "--out", str(out), "-q", *extra]) == 0
    return pd.read_csv(out / "measurements.csv").iloc[0]


def test_float_counts_cmyk_and_implausible_scales(tmp_path, capsys):
    """Float pixels outside [0, 1] are rescaled by their own range (not clipped to a uniform image), a CMYK
    JPEG is read as RGB, and a pixel size beyond 1 pm..1 m per pixel is refused (flag) or ignored (metadata)."""
    import tifffile
    from PIL import Image

    grey = _discs([(150, 120), (250, 120)])
    Image.fromarray((255 * grey).astype(np.uint8)).save(tmp_path / "ref.png")
    tifffile.imwrite(tmp_path / "counts.tif", (4095 * grey).astype(np.float32))      # raw counts as floats
    tifffile.imwrite(tmp_path / "offset.tif", (grey + 5.0).astype(np.float32))       # an offset float image
    Image.fromarray((255 * grey).astype(np.uint8)).convert("RGB").convert("CMYK").save(tmp_path / "cmyk.jpg")
    ref = _measured_row(tmp_path, "ref.png", "--pixel-size", "1")
    assert ref["status"] == "ok"
    for name, tol in (("counts.tif", 1e-3), ("offset.tif", 1e-3), ("cmyk.jpg", 0.01)):
        row = _measured_row(tmp_path, name, "--pixel-size", "1")
        assert row["status"] == "ok", (name, row["status"])
        assert row["doublet_length_um"] == pytest.approx(ref["doublet_length_um"], rel=tol), name
    for bad in ("1e300", "1e-300"):
        out = tmp_path / f"bad{bad}"
        assert main(["measure", str(tmp_path / "ref.png"), "--pixel-size", bad, "--out", str(out), "-q"]) == 2
        assert not out.exists()
        assert "--pixel-size" in capsys.readouterr().err
    tifffile.imwrite(tmp_path / "huge.ome.tif", (255 * grey).astype(np.uint8), ome=True,
                     metadata={"axes": "YX", "PhysicalSizeX": 1e300, "PhysicalSizeY": 1e300,
                               "PhysicalSizeXUnit": "µm", "PhysicalSizeYUnit": "µm"})
    assert main(["measure", str(tmp_path / "huge.ome.tif"), "--out", str(tmp_path / "h"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "--pixel-size: needed" in err and "outside" in err
