"""``spherofuse render``: frames, video, colours, cameras, surfaces, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from spherofuse.cli import main
from spherofuse.errors import InputError
from spherofuse.viz.render import FrameRenderer, RenderOptions, render_run, render_still
from spherofuse.viz.scene import RunData, nice_length, parse_frames

SMALL = dict(width=192, height=108, ssaa=1)


def test_render_writes_pngs_and_mp4(viz_run, tmp_path):
    import imageio_ffmpeg

    out = tmp_path / "render"
    res = render_run(viz_run, out, opts=RenderOptions(show="particles", **SMALL), fps=10, quiet=True)
    pngs = sorted((out / "frames").glob("frame_*.png"))
    assert [p.name for p in pngs] == [f"frame_{i:05d}.png" for i in range(12)]
    assert Image.open(pngs[0]).size == (192, 108)
    reader = imageio_ffmpeg.read_frames(str(res["video"]))
    meta = next(reader)
    frames = list(reader)
    assert meta["size"] == (192, 108) and len(frames) == 12
    assert not list(out.glob(".*partial*"))  # nothing half-written left


def test_existing_output_needs_force(viz_run, tmp_path):
    out = tmp_path / "r"
    render_run(viz_run, out, opts=RenderOptions(**SMALL), frames="0:2", video=False, quiet=True)
    with pytest.raises(InputError, match="force"):
        render_run(viz_run, out, opts=RenderOptions(**SMALL), frames="0:2", video=False, quiet=True)
    render_run(viz_run, out, opts=RenderOptions(**SMALL), frames="0:2", video=False, quiet=True, force=True)


def test_spheroids_are_red_and_green_side_by_side(viz_run):
    img = render_still(viz_run, 0, opts=RenderOptions(show="particles", overlay=False, **SMALL)).astype(int)
    left, right = img[:, : img.shape[1] // 2], img[:, img.shape[1] // 2 :]
    red = (left[..., 0] > left[..., 1] + 60).sum()
    green = (right[..., 1] > right[..., 0] + 40).sum()
    assert red > 500 and green > 500  # spheroid 0 (left, -x) red, spheroid 1 green
    assert (right[..., 0] > right[..., 1] + 60).sum() < 0.05 * red


def test_field_colouring_uses_the_colour_map(viz_run):
    base = render_still(viz_run, 11, opts=RenderOptions(show="particles", overlay=False, **SMALL))
    img = render_still(
        viz_run,
        11,
        opts=RenderOptions(field="plastic_strain", cmap="viridis", overlay=False, show="particles", **SMALL),
    )
    assert np.abs(base.astype(int) - img.astype(int)).mean() > 5
    # viridis has no red-dominant colour (R > G + 60 and R > B + 60): a field picture has no red particle
    i = img.astype(int)
    assert ((i[..., 0] > i[..., 1] + 60) & (i[..., 0] > i[..., 2] + 60)).sum() < 20


def test_camera_presets_differ_and_orbit_turns(viz_run):
    with RunData(viz_run) as run:
        pics = {}
        for cam in ("side", "top", "front", "oblique"):
            r = FrameRenderer(
                run, RenderOptions(camera=cam, show="particles", overlay=False, **SMALL), np.arange(3)
            )
            pics[cam] = r.render(0, 0).astype(int)
        for a in pics:
            for b in pics:
                if a < b:
                    assert np.abs(pics[a] - pics[b]).mean() > 1, (a, b)
        r = FrameRenderer(
            run, RenderOptions(camera="orbit", show="particles", overlay=False, **SMALL), np.zeros(8, int)
        )
        assert (
            np.abs(r.render(0, 0).astype(int) - r.render(2, 0).astype(int)).mean() > 1
        )  # same frame, turned


def test_front_view_shows_one_spheroid_in_front_of_the_other(viz_run):
    # looking along -x from +x, spheroid 1 (green, at +x) hides spheroid 0 (red)
    img = render_still(
        viz_run, 0, opts=RenderOptions(camera="front", show="particles", overlay=False, **SMALL)
    )
    img = img.astype(int)
    assert (img[..., 1] > img[..., 0] + 40).sum() > 10 * max(1, (img[..., 0] > img[..., 1] + 60).sum())


def test_surfaces_drawn_for_frames_with_meshes(viz_run, tmp_path):
    res = render_run(
        viz_run, tmp_path / "s", opts=RenderOptions(show="surfaces", **SMALL), video=False, quiet=True
    )
    assert list(res["frames"]) == [0, 4, 8]
    surf = np.asarray(Image.open(tmp_path / "s" / "frames" / "frame_00004.png")).astype(int)
    with RunData(viz_run) as run:
        r = FrameRenderer(run, RenderOptions(show="particles", **SMALL), np.array([4]))
        part = r.render(0, 4).astype(int)
    assert np.abs(surf - part).mean() > 2
    both = render_still(viz_run, 4, opts=RenderOptions(show="both", **SMALL)).astype(int)
    assert np.abs(both - surf).mean() > 1 and np.abs(both - part).mean() > 1
    # auto picks particles when some frames lack meshes, surfaces when all have them
    assert (
        render_run(
            viz_run, tmp_path / "a", opts=RenderOptions(**SMALL), frames="0,4", video=False, quiet=True
        )["show"]
        == "surfaces"
    )
    assert (
        render_run(
            viz_run, tmp_path / "b", opts=RenderOptions(**SMALL), frames="0:3", video=False, quiet=True
        )["show"]
        == "particles"
    )


def test_surfaces_coloured_by_field(viz_run):
    img = render_still(
        viz_run,
        8,
        opts=RenderOptions(show="surfaces", field="stress_norm", cmap="inferno", overlay=False, **SMALL),
    )
    assert img.std() > 5


def test_overlay_draws_time_and_scale(viz_run):
    a = render_still(viz_run, 0, opts=RenderOptions(show="particles", overlay=True, **SMALL)).astype(int)
    b = render_still(viz_run, 0, opts=RenderOptions(show="particles", overlay=False, **SMALL)).astype(int)
    diff = np.abs(a - b).sum(axis=2) > 30
    h, w = diff.shape
    assert diff[: h // 4, : w // 3].any()  # time stamp, upper left
    assert diff[-h // 4 :, : w // 3].any()  # scale bar, lower left
    with RunData(viz_run) as run:
        assert run.time_label(11) == "t = 0.06 h"  # 1.1 sim. time units * 0.05 h
        assert run.length_unit() == (200.0, "µm")


def test_plain_run_simulation_units_and_three_colours(viz_run_plain):
    with RunData(viz_run_plain) as run:
        assert run.field_names == ["spheroid", "velocity"]
        assert run.length_unit() == (1.0, "sim. units")
        assert run.time_label(0) == "t = 0"
    img = render_still(viz_run_plain, 0, opts=RenderOptions(show="particles", overlay=False, **SMALL)).astype(
        int
    )
    blue = (img[..., 2] > img[..., 0] + 40) & (img[..., 2] > img[..., 1] + 20)
    assert blue.sum() > 100  # the third spheroid is blue


def test_helpers():
    assert nice_length(0.37) == 0.2 and nice_length(730) == 500 and nice_length(1.0) == 1.0
    assert list(parse_frames("2:8:3", 10)) == [2, 5] and list(parse_frames("-1", 10)) == [9]
    with pytest.raises(InputError, match="^frames:"):
        parse_frames("5:5", 10)
    with pytest.raises(InputError, match="outside"):
        parse_frames("12", 10)


@pytest.mark.parametrize(
    "opts, match",
    [
        (dict(field="pressure"), r"field: unknown field 'pressure'; allowed: spheroid, velocity, density"),
        (
            dict(camera="isometric"),
            r"camera: unknown value 'isometric'; allowed: side, top, front, oblique, orbit",
        ),
        (dict(cmap="jet"), r"cmap: unknown value 'jet'; allowed: viridis"),
        (dict(show="mesh"), r"show: unknown value 'mesh'; allowed: auto, particles, surfaces, both"),
    ],
)
def test_bad_options(viz_run, tmp_path, opts, match):
    with pytest.raises(InputError, match=match):
        render_run(viz_run, tmp_path / "x", opts=RenderOptions(**opts, **SMALL), quiet=True)
    assert not (tmp_path / "x").exists()  # nothing written


def test_missing_field_names_the_fields_there(viz_run_plain, tmp_path):
    with pytest.raises(InputError, match=r"'density' is not stored .*fields available: spheroid, velocity$"):
        render_run(viz_run_plain, tmp_path / "x", opts=RenderOptions(field="density", **SMALL), quiet=True)
    with pytest.raises(InputError, match="needs meshes"):
        render_run(viz_run_plain, tmp_path / "x", opts=RenderOptions(show="surfaces", **SMALL), quiet=True)


def test_cli_errors_are_one_line_exit_2(viz_run, viz_empty_run, tmp_path, capsys):
    cases = [
        [str(viz_run), "--field", "bogus"],
        [str(viz_run), "--camera", "bogus"],
        [str(viz_empty_run)],
        [str(tmp_path)],  # no trajectory.h5
        [str(tmp_path / "missing")],
        [str(viz_run), "--size", "big"],
    ]
    for args in cases:
        assert main(["render", *args, "--out", str(tmp_path / "o"), "-q"]) == 2, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("spherofuse render: error: "), err
    assert main(["render", str(viz_empty_run), "-q"]) == 2
    assert "holds no frames" in capsys.readouterr().err


def test_cli_render_ok(viz_run, tmp_path, capsys):
    out = tmp_path / "cli"
    assert (
        main(
            [
                "render",
                str(viz_run),
                "--out",
                str(out),
                "--frames",
                "0:4",
                "--size",
                "96x54",
                "--ssaa",
                "1",
                "--field",
                "density",
                "--camera",
                "oblique",
                "-q",
            ]
        )
        == 0
    )
    assert len(list((out / "frames").glob("*.png"))) == 4 and (out / "fusion.mp4").stat().st_size > 0


def test_neighbours_never_share_a_colour_on_the_19_spheroid_sheet():
    from spherofuse.scenario import Scenario
    from spherofuse.viz.scene import spheroid_colours

    examples = Path(__file__).resolve().parents[2] / "examples"
    sheet = Scenario.from_toml(examples / "hexagonal_sheet.toml").spheroids
    centres = np.array([s["centre"] for s in sheet], float)
    radii = np.array([s["radius"] for s in sheet], float)
    assert len(sheet) == 19
    colours = spheroid_colours(len(sheet), centres, radii)
    d = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    touching = (d < 1.25 * (radii[:, None] + radii[None])) & ~np.eye(len(sheet), dtype=bool)
    assert touching.sum() >= 2 * 42                     # the 42 contacts of a 19-disc hexagon
    for i, j in zip(*np.nonzero(touching), strict=True):
        assert not np.allclose(colours[i], colours[j]), (i, j)
    assert np.allclose(spheroid_colours(2), [[0.84, 0.15, 0.16], [0.17, 0.63, 0.17]])   # the paper's two
