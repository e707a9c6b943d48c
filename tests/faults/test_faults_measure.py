"""Bad input to ``spherofuse measure``: every case exits 2 with one line, no traceback, and writes nothing.

Self-contained (its own fixtures): each case builds its inputs in a fresh folder, runs the command in
process, and checks that the folder holds exactly the inputs afterwards.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from spherofuse.cli import main


def _doublet_image() -> np.ndarray:
    """A small bright doublet on a dark background (uint8), measurable as it is."""
    yy, xx = np.mgrid[0:120, 0:180].astype(float)
    disc = (np.hypot(xx - 65, yy - 60) < 32) | (np.hypot(xx - 115, yy - 60) < 32)
    return np.where(disc, 200, 20).astype(np.uint8)


def _png(path: Path, arr: np.ndarray | None = None) -> Path:
    import imageio.v3 as iio

    iio.imwrite(path, _doublet_image() if arr is None else arr)
    return path


def _tif(path: Path, arr: np.ndarray, **kw) -> Path:
    import tifffile

    tifffile.imwrite(path, arr, **kw)
    return path


def _png_claiming(path: Path, width: int, height: int) -> Path:
    """A PNG whose header claims ``width`` x ``height`` pixels, with one tiny data chunk."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 16))
                     + chunk(b"IEND", b""))
    return path


def _tif_claiming(path: Path, width: int, height: int) -> Path:
    """A little-endian TIFF whose IFD claims ``width`` x ``height`` 8-bit pixels in one 64-byte strip."""
    entries = [(256, 4, 1, width), (257, 4, 1, height), (258, 3, 1, 8), (259, 3, 1, 1), (262, 3, 1, 1),
               (273, 4, 1, 8), (278, 4, 1, height), (279, 4, 1, width * height)]
    ifd_at = 8 + 64
    body = struct.pack("<2sHI", b"II", 42, ifd_at) + b"\0" * 64
    ifd = struct.pack("<H", len(entries))
    for tag, typ, count, value in entries:
        ifd += struct.pack("<HHII", tag, typ, count, value) if typ == 4 else struct.pack("<HHIHH", tag, typ,
                                                                                              count, value, 0)
    path.write_bytes(body + ifd + struct.pack("<I", 0))
    return path


def _truncated(src: Path, dst: Path, keep: float) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[:max(1, int(len(data) * keep))])
    return dst


def _jpeg(path: Path) -> Path:
    import imageio.v3 as iio

    iio.imwrite(path, _doublet_image(), extension=".jpg")
    return path


# each case: (id, build(folder) -> argv after "measure" without --out, expected text in the message)
def _ok(d):
    return [str(_png(d / "a.png")), "--pixel-size", "1"]


CASES = [
    # options, each checked before any file is opened
    ("smooth-nan", lambda d: _ok(d) + ["--smooth", "nan"], "--smooth"),
    ("smooth-negative", lambda d: _ok(d) + ["--smooth", "-1"], "--smooth"),
    ("smooth-inf", lambda d: _ok(d) + ["--smooth", "inf"], "--smooth"),
    ("smooth-huge", lambda d: _ok(d) + ["--smooth", "1e9"], "--smooth"),
    ("smooth-text", lambda d: _ok(d) + ["--smooth", "abc"], "--smooth"),
    ("min-area-negative", lambda d: _ok(d) + ["--min-area", "-5"], "--min-area"),
    ("min-area-zero", lambda d: _ok(d) + ["--min-area", "0"], "--min-area"),
    ("min-area-fraction", lambda d: _ok(d) + ["--min-area", "2.5"], "--min-area"),
    ("min-contrast-nan", lambda d: _ok(d) + ["--min-contrast", "nan"], "--min-contrast"),
    ("min-contrast-negative", lambda d: _ok(d) + ["--min-contrast", "-1"], "--min-contrast"),
    ("min-contrast-inf", lambda d: _ok(d) + ["--min-contrast", "inf"], "--min-contrast"),
    ("pixel-size-zero", lambda d: [str(_png(d / "a.png")), "--pixel-size", "0"], "--pixel-size"),
    ("pixel-size-negative", lambda d: [str(_png(d / "a.png")), "--pixel-size", "-1"], "--pixel-size"),
    ("pixel-size-nan", lambda d: [str(_png(d / "a.png")), "--pixel-size", "nan"], "--pixel-size"),
    ("pixel-size-inf", lambda d: [str(_png(d / "a.png")), "--pixel-size", "inf"], "--pixel-size"),
    ("pixel-size-missing", lambda d: [str(_png(d / "a.png"))], "--pixel-size"),
    ("channel-5-of-grey", lambda d: _ok(d) + ["--channel", "5"], "channel 5"),
    ("channel-3-of-rgb", lambda d: [str(_png(d / "c.png", np.repeat(_doublet_image()[..., None], 3, 2))),
                                    "--pixel-size", "1", "--channel", "3"], "channel 3"),
    ("channel-4-of-stack", lambda d: [str(_tif(d / "s.tif", np.stack([_doublet_image()] * 4),
                                               photometric="minisblack")),
                                      "--pixel-size", "1", "--channel", "4"], "channel 4"),
    ("channel-negative", lambda d: _ok(d) + ["--channel", "-1"], "--channel"),
    ("channel-empty", lambda d: _ok(d) + ["--channel", ""], "--channel"),
    ("channel-unknown-name", lambda d: _ok(d) + ["--channel", "dapi"], "dapi"),
    ("plane-negative", lambda d: _ok(d) + ["--plane", "-1"], "--plane"),
    ("plane-out-of-range", lambda d: _ok(d) + ["--plane", "3"], "--plane"),
    ("plane-with-project", lambda d: _ok(d) + ["--plane", "0", "--project", "max"], "--plane"),
    ("project-unknown", lambda d: _ok(d) + ["--project", "median"], "--project"),
    ("planes-without-projection", lambda d: [str(_tif(d / "z.tif", np.stack([_doublet_image()] * 3),
                                                      imagej=True, metadata={"axes": "ZYX"})),
                                             "--pixel-size", "1"], "--project"),
    ("pages-unknown", lambda d: _ok(d) + ["--pages", "slices"], "--pages"),
    ("polarity-unknown", lambda d: _ok(d) + ["--polarity", "grey"], "--polarity"),
    ("interval-zero", lambda d: _ok(d) + ["--interval", "0"], "--interval"),
    ("interval-nan", lambda d: _ok(d) + ["--interval", "nan"], "--interval"),
    ("interval-negative", lambda d: _ok(d) + ["--interval", "-2"], "--interval"),
    ("thresholds-decreasing", lambda d: _ok(d) + ["--thresholds", "0.5,0.2,0.9"], "--thresholds"),
    ("thresholds-text", lambda d: _ok(d) + ["--thresholds", "low"], "--thresholds"),
    ("unknown-option", lambda d: _ok(d) + ["--bogus"], "--bogus"),
    ("series-of-stacks", lambda d: [str(_tif(d / "t.tif", np.stack([_doublet_image()] * 2), imagej=True,
                                             metadata={"axes": "TYX"})), "--pixel-size", "1", "--series"],
     "--series"),
    # files
    ("missing-file", lambda d: [str(d / "nothing.png"), "--pixel-size", "1"], "nothing.png"),
    ("empty-folder", lambda d: [str((d / "empty").mkdir() or d / "empty"), "--pixel-size", "1"], "empty"),
    ("folder-named-tif", lambda d: [str((d / "dir.tif").mkdir() or d / "dir.tif"), "--pixel-size", "1"],
     "dir.tif"),
    ("fifo", lambda d: [(os.mkfifo(d / "pipe.png"), str(d / "pipe.png"))[1], "--pixel-size", "1"], "pipe.png"),
    ("empty-png", lambda d: [str((d / "e.png").write_bytes(b"") and d / "e.png" or d / "e.png"),
                             "--pixel-size", "1"], "e.png"),
    ("empty-tif", lambda d: [str((d / "e.tif").write_bytes(b"") and d / "e.tif" or d / "e.tif"),
                             "--pixel-size", "1"], "e.tif"),
    ("text-as-png", lambda d: [str((d / "t.png").write_text("hello") and d / "t.png"), "--pixel-size", "1"],
     "t.png"),
    ("text-as-tif", lambda d: [str((d / "t.tif").write_text("hello") and d / "t.tif"), "--pixel-size", "1"],
     "t.tif"),
    ("tiff-magic-only", lambda d: [str((d / "m.tif").write_bytes(b"II*\x00 not a tiff") and d / "m.tif"),
                                   "--pixel-size", "1"], "m.tif"),
    ("png-magic-only", lambda d: [str((d / "m.png").write_bytes(b"\x89PNG\r\n\x1a\n broken") and d / "m.png"),
                                  "--pixel-size", "1"], "m.png"),
    ("truncated-png", lambda d: [str(_truncated(_png(d / "src.png"), d / "cut.png", 0.5)), "--pixel-size", "1"],
     "cut.png"),
    ("truncated-tif-header", lambda d: [str(_truncated(_tif(d / "src.tif", _doublet_image()), d / "cut.tif",
                                                       0.02)), "--pixel-size", "1"], "cut.tif"),
    ("truncated-tif-data", lambda d: [str(_truncated(_tif(d / "src.tif", _doublet_image(), compression="zlib"),
                                                     d / "cut.tif", 0.6)), "--pixel-size", "1"], "cut.tif"),
    ("truncated-jpeg", lambda d: [str(_truncated(_jpeg(d / "src.jpg"), d / "cut.jpg", 0.3)), "--pixel-size", "1"],
     "cut.jpg"),
    ("huge-png-header", lambda d: [str(_png_claiming(d / "huge.png", 100_000, 100_000)), "--pixel-size", "1"],
     "huge.png"),
    ("huge-tif-header", lambda d: [str(_tif_claiming(d / "huge.tif", 100_000, 30_000)), "--pixel-size", "1"],
     "huge.tif"),
    ("tiny-image", lambda d: [str(_png(d / "tiny.png", np.zeros((4, 4), np.uint8))), "--pixel-size", "1"],
     "tiny.png"),
    ("one-pixel-wide", lambda d: [str(_tif(d / "line.tif", np.zeros((200, 1), np.uint8))), "--pixel-size", "1"],
     "line.tif"),
    ("non-finite-pixels", lambda d: [str(_tif(d / "nan.tif", np.full((64, 64), np.nan, np.float32))),
                                     "--pixel-size", "1"], "nan.tif"),
    ("complex-pixels", lambda d: [str(_tif(d / "cx.tif", np.zeros((64, 64), np.complex64))), "--pixel-size", "1"],
     "cx.tif"),
    ("unknown-suffix-given", lambda d: [str((d / "a.bmp").write_bytes(b"BM") and d / "a.bmp"), "--pixel-size", "1"],
     "a.bmp"),
    # scale: non-square pixels are refused, with or without --pixel-size; a unit that is no length gives no scale
    ("non-square-tiff-resolution", lambda d: [str(_tif(d / "aniso.tif", _doublet_image(), resolution=(8000, 4000),
                                                       resolutionunit=3))], "not square"),
    ("non-square-given-size", lambda d: [str(_tif(d / "aniso.tif", _doublet_image(), resolution=(8000, 4000),
                                                  resolutionunit=3)), "--pixel-size", "1"], "not square"),
    ("non-square-imagej", lambda d: [str(_tif(d / "ij.tif", _doublet_image(), imagej=True, resolution=(0.8, 0.5),
                                              metadata={"unit": "micron"}))], "not square"),
    ("non-square-ome", lambda d: [str(_tif(d / "o.ome.tif", _doublet_image(), ome=True,
                                           metadata={"PhysicalSizeX": 1.0, "PhysicalSizeY": 2.0}))], "not square"),
    ("imagej-unit-pixel", lambda d: [str(_tif(d / "px.tif", _doublet_image(), imagej=True, resolution=(0.8, 0.8),
                                              metadata={"unit": "pixel"}))], "ImageJ unit 'pixel'"),
    ("imagej-unit-unknown", lambda d: [str(_tif(d / "u.tif", _doublet_image(), imagej=True, resolution=(2.0, 2.0),
                                                metadata={"unit": "furlong"}))], "ImageJ unit 'furlong'"),
    ("tiff-unit-none", lambda d: [str(_tif(d / "n.tif", _doublet_image(), resolution=(2.0, 2.0),
                                           resolutionunit=1))], "resolution unit is NONE, which states no length"),
    ("imagej-unit-empty", lambda d: [str(_tif(d / "e.tif", _doublet_image(), imagej=True, resolution=(2.0, 2.0),
                                              metadata={"unit": ""}))], "ImageJ unit is empty"),
    ("imagej-zero-resolution", lambda d: [str(_tif(d / "z.tif", _doublet_image(), imagej=True,
                                                   resolution=(0.0, 0.0), metadata={"unit": "micron"}))],
     "resolution tag is 0 pixels per micron"),
    ("ome-zero-size", lambda d: [str(_tif(d / "z.ome.tif", _doublet_image(), ome=True,
                                          metadata={"PhysicalSizeX": 0.0, "PhysicalSizeY": 0.0}))],
     "PhysicalSizeX '0.0' µm is not a positive length"),
    ("two-files-lack-scale", lambda d: [str(_png(d / "a.png")), str(_png(d / "b.png"))],
     "no pixel size in the metadata of a.png, b.png"),
    ("channel-name-ambiguous", lambda d: [str(_tif(d / "dup.tif", np.stack([_doublet_image()] * 2), imagej=True,
                                                   metadata={"axes": "CYX", "Labels": ["GFP", "GFP"]})),
                                          "--pixel-size", "1", "--channel", "gfp"], "ambiguous: channels 0, 1"),
    ("series-frame-lacks-scale", lambda d: [str(((d / "ts").mkdir(), _png(d / "ts" / "t0.png"),
                                                 _tif(d / "ts" / "t1.tif", _doublet_image(), resolution=(1e4, 1e4),
                                                      resolutionunit=3))[0] or d / "ts"), "--series"],
     "t0.png"),
    ("series-pixel-sizes-differ", lambda d: [str(_tif(d / "f0.tif", _doublet_image(), resolution=(2e4, 2e4),
                                                      resolutionunit=3)),
                                                 str(_tif(d / "f1.tif", _doublet_image(), resolution=(1e4, 1e4),
                                                      resolutionunit=3)), "--series"], "differ in pixel size"),
    ("series-image-sizes-differ", lambda d: [str(_png(d / "f0.png")),
                                             str(_png(d / "f1.png", _doublet_image()[:, :170])),
                                             "--series", "--pixel-size", "1"], "differ in size"),
    ("one-bad-in-folder", lambda d: [str(((d / "imgs").mkdir(), _png(d / "imgs" / "good.png"),
                                          (d / "imgs" / "bad.png").write_text("x"))[0] or d / "imgs"),
                                     "--pixel-size", "1"], "bad.png"),
]


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_measure_input(tmp_path, capsys, case):
    _, build, expected = case
    inputs = tmp_path / "in"
    inputs.mkdir()
    argv = ["measure"] + build(inputs) + ["--out", str(tmp_path / "out"), "-q"]
    before = _listing(tmp_path)
    try:
        rc = main(argv)
    except SystemExit as exc:           # argparse's own usage errors (one line, see spherofuse.cli._Parser)
        rc = exc.code
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert "Traceback" not in err and len(lines) == 1, err
    assert expected in lines[0], lines[0]
    assert _listing(tmp_path) == before and not (tmp_path / "out").exists()


def test_at_least_forty_cases():
    assert len(CASES) >= 40


def test_existing_results_are_kept(tmp_path, capsys):
    """An output folder that holds results is refused without --force (and left as it was)."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "measurements.csv").write_text("old\n")
    rc = main(["measure", str(_png(tmp_path / "a.png")), "--pixel-size", "1", "--out", str(out), "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--out" in err[0]
    assert (out / "measurements.csv").read_text() == "old\n"
    (tmp_path / "file").write_text("x")
    rc = main(["measure", str(tmp_path / "a.png"), "--pixel-size", "1", "--out", str(tmp_path / "file"), "-q"])
    assert rc == 2 and "--out" in capsys.readouterr().err


def test_good_input_is_measured(tmp_path, capsys):
    """The inputs the cases spoil are good as they are (so each case fails for its own reason)."""
    import pandas as pd

    rc = main(["measure", str(_png(tmp_path / "a.png")), "--pixel-size", "1", "--out", str(tmp_path / "o"), "-q"])
    assert rc == 0, capsys.readouterr().err
    df = pd.read_csv(tmp_path / "o" / "measurements.csv")
    assert df["status"].tolist() == ["ok"] and abs(df["doublet_length_um"][0] - 114) < 3


def test_folder_with_some_unscaled_files(tmp_path, capsys):
    """A folder where some files state a pixel size and some do not: those with one are measured, the others
    are rows with a ``skipped`` status and are named on stderr."""
    import pandas as pd

    folder = tmp_path / "imgs"
    folder.mkdir()
    _png(folder / "plain.png")
    _tif(folder / "scaled.tif", _doublet_image(), resolution=(1e4, 1e4), resolutionunit=3)   # 1 µm per pixel
    _tif(folder / "pixel.tif", _doublet_image(), imagej=True, resolution=(1.0, 1.0), metadata={"unit": "pixel"})
    rc = main(["measure", str(folder), "--out", str(tmp_path / "o"), "--no-overlays"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "skipped 2 file(s) without a pixel size" in err and "plain.png" in err and "pixel.tif" in err
    df = pd.read_csv(tmp_path / "o" / "measurements.csv")
    df.index = df["file"].map(lambda p: Path(p).name)
    assert df.loc["scaled.tif", "status"] == "ok" and df.loc["scaled.tif", "pixel_size_um"] == pytest.approx(1.0)
    assert df.loc["plain.png", "status"].startswith("skipped: no pixel size")
    assert "ImageJ unit 'pixel'" in df.loc["pixel.tif", "status"]
    assert np.isnan(df.loc["plain.png", "doublet_length_um"])
