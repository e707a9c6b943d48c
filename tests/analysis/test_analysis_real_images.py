"""``measure`` on real spheroid micrographs (confocal, speckled nuclei, dark core; ``tests/analysis/data``).

Doublets are two copies of real single spheroids side by side (maximum projection), their truth the union
of the bodies' hulls (``real_doublets.py``).  Required: length and width within 5 %, neck within 10 %, a single
spheroid one round body (no neck) with its diameter within 5 %; the TIFF stacks are measured without
``--pixel-size`` (scale from their resolution tag), by default over all channels (their maximum).  Two
barely touching cases are strict expected failures: their neck is not yet within 10 %.  Accuracy over all
overlaps and channels: ``validation/morphology/real_images.md``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import real_doublets as rd

from spherofuse.analysis.image import measure_image
from spherofuse.analysis.micrograph import read_micrograph
from spherofuse.cli import main

LW_TOL, NECK_TOL = 0.05, 0.10


def _check(length, width, contact, truth, pixel, what):
    assert abs(length / (pixel * truth.length) - 1) < LW_TOL, (what, "length", length / pixel, truth.length)
    assert abs(width / (pixel * truth.width) - 1) < LW_TOL, (what, "width", width / pixel, truth.width)
    assert abs(contact / (pixel * truth.contact) - 1) < NECK_TOL, (what, "neck", contact / pixel, truth.contact)


def _measure_cli(tmp_path, inputs, *extra):
    out = tmp_path / "out"
    rc = main(["measure", *map(str, inputs), "--out", str(out), "-q", *extra])
    assert rc == 0
    return pd.read_csv(out / "measurements.csv"), out


def test_single_spheroids_one_round_body(tmp_path):
    """Each single spheroid, from its PNG composite and from its 4-channel stack (no --pixel-size)."""
    df, out = _measure_cli(tmp_path, [rd.DATA / "fucci_spheroid_2_crop.tif", rd.DATA / "fucci_spheroid_3_crop.tif"])
    assert df["status"].tolist() == ["ok", "ok"]
    assert set(df["pixel_size_source"]) == {"tiff-resolution-per-um"}
    assert np.allclose(df["pixel_size_um"], rd.PIXEL_UM, rtol=1e-4)
    for n, row in zip((2, 3), df.itertuples(), strict=True):
        s = rd.single(n)
        t = s["truth"]
        # one round body, not a fused doublet: no neck, so no contact, sin^2(theta) or fusion class;
        # length and width = its diameters
        assert row.bodies == 1 and row.fusion_class == "single"
        assert np.isnan(row.contact_length_um) and np.isnan(row.sin2_theta) and np.isnan(row.fusion_angle_deg)
        assert row.aspect_ratio < 1.1
        assert abs(row.doublet_length_um / (rd.PIXEL_UM * t.length) - 1) < LW_TOL
        assert abs(row.doublet_width_um / (rd.PIXEL_UM * t.width) - 1) < LW_TOL
        assert (out / row.overlay).stat().st_size > 5000
        m = measure_image(s["rgb"].astype(float) / 255 @ rd.LUMINANCE, rd.PIXEL_UM).measures
        assert not m.has_waist and m.aspect_ratio < 1.1
        assert abs(m.length / (rd.PIXEL_UM * t.length) - 1) < LW_TOL
        assert abs(m.width / (rd.PIXEL_UM * t.width) - 1) < LW_TOL
        assert abs(np.sqrt(4 * m.projected_area / np.pi) / (rd.PIXEL_UM * 2 * np.sqrt(s["mask"].sum() / np.pi))
                   - 1) < LW_TOL


# the neck of some barely touching doublets (centre distance 0.98 and 0.95 diameters) is not yet measured
# within 10 % (the body-scale smoothing fills the cusp; validation/morphology/real_images.md): expected to
# fail, strictly, so that a fix shows
_BARELY = pytest.mark.xfail(strict=True, reason="neck of barely touching doublets: up to 25 % (real_images.md)")
# (left, right, centre distance / diameter, source): barely touching (0.98) to well fused (0.6)
DOUBLETS = [(2, 2, 0.98, "png"), (3, 3, 0.95, "tif"),
            pytest.param(2, 2, 0.98, "tif", marks=_BARELY), pytest.param(3, 3, 0.95, "png", marks=_BARELY),
            (2, 2, 0.9, "png"), (3, 3, 0.9, "tif"), (2, 3, 0.8, "png"), (2, 2, 0.8, "tif"),
            (3, 3, 0.7, "png"), (2, 3, 0.7, "tif"), (2, 2, 0.6, "png"), (3, 3, 0.6, "tif"),
            (3, 3, 0.8, "hollow"), (2, 3, 0.7, "nuclei")]


@pytest.mark.parametrize("a,b,overlap,source", DOUBLETS)
def test_real_doublets(tmp_path, a, b, overlap, source):
    d = rd.doublet(a, b, overlap)
    if source == "png":          # the RGB composite (luminance), pixel size given
        m = measure_image(d["rgb"].astype(float) / 255 @ rd.LUMINANCE, rd.PIXEL_UM).measures
        assert m.has_waist
        _check(m.length, m.width, m.contact, d["truth"], rd.PIXEL_UM, source)
        return
    # the 4-channel stack through the command line, scale from the file: all channels (their maximum), the
    # red FUCCI channel (2: a hollow ring, dark necrotic core) or the nuclear stain (0: dimmer toward the centre)
    path = rd.write_stack(tmp_path / "doublet.tif", d["stack"])
    extra = {"tif": [], "hollow": ["--channel", "2"], "nuclei": ["--channel", "0"]}[source]
    df, _ = _measure_cli(tmp_path, [path], *extra)
    row = df.iloc[0]
    assert row["status"] == "ok" and row["pixel_size_source"] == "tiff-resolution-per-um"
    _check(row["doublet_length_um"], row["doublet_width_um"], row["contact_length_um"], d["truth"], rd.PIXEL_UM,
           source)


def test_sparse_channel_is_not_ok(tmp_path):
    """Channel 1 (green FUCCI: a sparse ring of cells at the rim) cannot outline the body: the row says so,
    instead of passing wrong numbers on as ``ok``."""
    d = rd.doublet(2, 2, 0.9)
    path = rd.write_stack(tmp_path / "doublet.tif", d["stack"])
    df, _ = _measure_cli(tmp_path, [path], "--channel", "1", "--no-overlays")
    status = df["status"].iloc[0]
    assert status.startswith("channel 1 disagrees with all channels together"), status
    # the numbers it would have passed on are indeed off (width) -- the check is not a false alarm
    assert abs(df["doublet_width_um"].iloc[0] / (rd.PIXEL_UM * d["truth"].width) - 1) > LW_TOL


def test_time_lapse_hyperstack(tmp_path):
    """An ImageJ hyperstack (T, C, Y, X) of a doublet fusing: one row per frame, time from the metadata."""
    import tifffile

    overlaps = (0.9, 0.75, 0.6)
    ds = [rd.doublet(3, 3, f) for f in overlaps]
    width = max(d["stack"].shape[-1] for d in ds)
    frames = np.stack([np.pad(d["stack"], ((0, 0), (0, 0), (0, width - d["stack"].shape[-1]))) for d in ds])
    path = tmp_path / "fusion.tif"
    tifffile.imwrite(path, frames, imagej=True, resolution=(0.8045, 0.8045),
                     metadata={"axes": "TCYX", "unit": "micron", "finterval": 1800.0,
                               "Labels": ["nuclei", "green", "red", "far-red"] * len(ds)})
    df, out = _measure_cli(tmp_path, [path], "--channel", "red")
    assert df["frame"].tolist() == [0, 1, 2] and np.allclose(df["time_h"], [0.0, 0.5, 1.0])
    assert set(df["time_source"]) == {"imagej"} and set(df["pixel_size_source"]) == {"imagej"}
    assert set(df["series"]) == {"fusion.tif"} and len(list((out / "overlays").glob("*.png"))) == 3
    for row, d in zip(df.itertuples(), ds, strict=True):
        _check(row.doublet_length_um, row.doublet_width_um, row.contact_length_um, d["truth"], rd.PIXEL_UM, "t")
    assert df["sin2_theta"].is_monotonic_increasing
    # the curve is an in-vitro table for compare (every row a sample, classified by its own sin^2 theta)
    from spherofuse.analysis.stats import read_in_vitro
    assert len(read_in_vitro(out / "measurements.csv")) == 3


def test_ome_planes_channels_and_series_folder(tmp_path):
    """OME-TIFF with planes and named channels; a folder of frames with --series --interval."""
    import imageio.v3 as iio
    import tifffile

    d = rd.doublet(2, 2, 0.7)
    stack = d["stack"]                                              # (C, Y, X)
    planes = np.stack([stack // 3, stack])                          # (Z, C, Y, X): a dim plane and the real one
    path = tmp_path / "ome.ome.tif"
    tifffile.imwrite(path, planes[None], ome=True,
                     metadata={"axes": "TZCYX", "PhysicalSizeX": 1.243, "PhysicalSizeXUnit": "µm",
                               "PhysicalSizeY": 1.243, "Channel": {"Name": ["nuclei", "green", "red", "far"]}})
    mg = read_micrograph(path, channel="nuclei", project="max")
    assert mg.pixel_size_source == "ome" and mg.pixel_size == pytest.approx(1.243)
    assert np.array_equal(mg.frames[0], stack[0] / 255.0)          # max over planes is the real plane
    df, _ = _measure_cli(tmp_path, [path], "--channel", "nuclei", "--project", "max")
    row = df.iloc[0]
    _check(row["doublet_length_um"], row["doublet_width_um"], row["contact_length_um"], d["truth"], 1.243, "ome")
    # channels last (a grey, not RGB, 4-sample TIFF) reads the same channel
    tifffile.imwrite(tmp_path / "last.tif", np.moveaxis(stack, 0, -1), photometric="minisblack", planarconfig="contig")
    assert np.array_equal(read_micrograph(tmp_path / "last.tif", channel=2).frames[0], stack[2] / 255.0)
    # a folder of PNG frames is one time-lapse with --series; time from --interval (hours)
    folder = tmp_path / "frames"
    folder.mkdir()
    frames = [rd.doublet(3, 3, f)["rgb"] for f in (0.8, 0.6)]
    width = max(im.shape[1] for im in frames)         # the frames of one time-lapse are alike in size
    for k, im in enumerate(frames):
        iio.imwrite(folder / f"t{k}.png", np.pad(im, ((0, 0), (0, width - im.shape[1]), (0, 0)), mode="edge"))
    out = tmp_path / "series"
    assert main(["measure", str(folder), "--series", "--interval", "0.25", "--pixel-size", "1.243",
                 "--no-overlays", "--out", str(out), "-q"]) == 0
    s = pd.read_csv(out / "measurements.csv")
    assert s["frame"].tolist() == [0, 1] and s["time_h"].tolist() == [0.0, 0.25]
    assert set(s["series"]) == {"frames"} and set(s["time_source"]) == {"interval"}
    assert s["contact_length_um"].is_monotonic_increasing
