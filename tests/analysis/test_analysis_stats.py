"""Comparison statistics equal scipy's; in-vitro tables are checked; compare writes table 5 and figure 21."""

from __future__ import annotations

import analysis_synth as sy
import numpy as np
import pandas as pd
import pytest
from scipy import stats

from spherofuse.analysis.profile import fusion_class
from spherofuse.analysis.stats import compare_samples, hedges_g, read_in_vitro, stars, to_markdown
from spherofuse.cli import main
from spherofuse.errors import InputError


def test_statistics_equal_scipy():
    rng = np.random.default_rng(1)
    x = rng.normal(10.0, 2.0, 17)
    y = rng.normal(11.5, 1.0, 9)
    r = compare_samples(x, y)
    ref = stats.ttest_ind(x, y, equal_var=False)
    assert r["t"] == pytest.approx(ref.statistic, rel=1e-12)
    assert r["p_value"] == pytest.approx(ref.pvalue, rel=1e-12)
    mw = stats.mannwhitneyu(x, y, alternative="two-sided")
    assert r["mannwhitney_u"] == mw.statistic and r["mannwhitney_p"] == pytest.approx(mw.pvalue, rel=1e-12)
    assert r["mean_in_vitro"] == pytest.approx(x.mean()) and r["sd_in_silico"] == pytest.approx(y.std(ddof=1))
    assert (r["n_in_vitro"], r["n_in_silico"]) == (17, 9)
    # Welch-Satterthwaite df, and scipy's own df where it reports one
    v1, v2 = x.var(ddof=1) / 17, y.var(ddof=1) / 9
    assert r["df"] == pytest.approx((v1 + v2) ** 2 / (v1 ** 2 / 16 + v2 ** 2 / 8), rel=1e-12)
    if hasattr(ref, "df"):
        assert r["df"] == pytest.approx(float(ref.df), rel=1e-10)
    # Hedges' g by hand on a known case
    a, b = np.array([1.0, 2.0, 3.0, 4.0]), np.array([2.0, 3.0, 4.0, 5.0, 6.0])
    sp = np.sqrt((3 * a.var(ddof=1) + 4 * b.var(ddof=1)) / 7)
    assert hedges_g(a, b) == pytest.approx((a.mean() - b.mean()) / sp * (1 - 3 / (4 * 9 - 9)))
    assert r["significant"] == (ref.pvalue < 0.05)
    assert stars(0.2) == "ns" and stars(0.03) == "*" and stars(0.004) == "**" and stars(1e-5) == "***"


def test_small_samples_are_not_tested():
    r = compare_samples([1.0], [2.0, 3.0])
    assert np.isnan(r["p_value"]) and "fewer than 2" in r["note"]


def test_in_vitro_missing_column_is_named(tmp_path):
    p = tmp_path / "v.csv"
    pd.DataFrame({"fusion_type": ["low"], "doublet_length_um": [1.0], "contact_length_um": [0.5]}).to_csv(p)
    with pytest.raises(InputError, match="doublet_width_um"):
        read_in_vitro(p)
    pd.DataFrame({"doublet_length_um": [1.0]}).to_csv(p)
    with pytest.raises(InputError, match="fusion_type"):
        read_in_vitro(p)
    with pytest.raises(InputError, match="does not exist"):
        read_in_vitro(tmp_path / "none.csv")


def _runs(tmp_path, thetas_per_run, make_run, analyze=False):
    """Run folders; their morphology.csv is written by ``analyze`` or, for speed, from the exact values."""
    units = {"system": "physical", "length_um": 100.0, "time_h": 1.0, "stress_pa": 1.0}
    dirs = []
    for k, thetas in enumerate(thetas_per_run):
        run = tmp_path / f"run{k}"
        if analyze:
            frames = [sy.doublet_ball_cloud(1.0 + 0.02 * k, th, 0.1, 0.1) for th in thetas]
            make_run(run, frames, units=units)
            assert main(["analyze", str(run), "--particle-radius", "0.1", "-q"]) == 0
        else:
            run.mkdir()
            rows = []
            for f, th in enumerate(thetas):
                t = sy.truth(100.0 * (1.0 + 0.02 * k), th)
                rows.append({"frame": f, "time": float(f), "silhouette_doublet_length_um": t["length"],
                             "silhouette_doublet_width_um": t["width"],
                             "silhouette_contact_length_um": t["contact"],
                             "silhouette_fusion_class": fusion_class(t["sin2_theta"])})
            pd.DataFrame(rows).to_csv(run / "morphology.csv", index=False)
        dirs.append(str(run))
    return dirs


def test_compare_cli(tmp_path, capsys, make_run):
    rng = np.random.default_rng(4)
    rows = []
    for ftype, th in (("Low fusion", 20.0), ("medium", 45.0), ("complete", 70.0)):
        t = sy.truth(100.0, th)
        for _ in range(8):
            rows.append({"file": "x.png", "status": "ok", "fusion_type": ftype,
                         "doublet_length_um": t["length"] * rng.normal(1, 0.05),
                         "doublet_width_um": t["width"] * rng.normal(1, 0.05),
                         "contact_length_um": t["contact"] * rng.normal(1, 0.05)})
    rows.append({"file": "bad.png", "status": "unreadable: x", "fusion_type": "low"})
    vitro = tmp_path / "vitro.csv"
    pd.DataFrame(rows).to_csv(vitro, index=False)
    runs = _runs(tmp_path, [(20.0,), (22.0,), (45.0,), (47.0,), (70.0,), (72.0,)], make_run)
    out = tmp_path / "cmp"
    assert main(["compare", "--in-vitro", str(vitro), "--in-silico", *runs, "--out", str(out), "-q"]) == 0
    table = pd.read_csv(out / "comparison.csv")
    assert set(table["fusion_type"]) == {"low", "medium", "complete"}
    assert len(table) == 9 and (table["n_in_vitro"] == 8).all() and (table["n_in_silico"] == 2).all()
    low_len = table[(table.fusion_type == "low") & (table.variable == "doublet_length_um")].iloc[0]
    samples = pd.read_csv(out / "in_silico_samples.csv")
    y = samples.loc[samples.fusion_type == "low", "doublet_length_um"].to_numpy()
    x = pd.DataFrame(rows[:8])["doublet_length_um"].to_numpy()
    # the CSV holds 6 significant digits; full precision is checked in test_statistics_equal_scipy
    assert low_len["p_value"] == pytest.approx(stats.ttest_ind(x, y, equal_var=False).pvalue, rel=1e-4)
    md = (out / "comparison.md").read_text()
    assert "| low | Doublet length |" in md and "Hedges" in md
    for ext in ("png", "svg"):
        assert (out / f"boxplots.{ext}").stat().st_size > 10_000
    import imageio.v3 as iio
    assert iio.imread(out / "boxplots.png").std() > 0
    assert to_markdown(table).count("\n") == 9 + 4


def test_compare_bad_input(tmp_path, capsys, make_run):
    vitro = tmp_path / "v.csv"
    pd.DataFrame({"fusion_type": ["low"], "doublet_length_um": [1.0], "doublet_width_um": [1.0]}).to_csv(vitro)
    runs = _runs(tmp_path, [(20.0,)], make_run, analyze=True)
    assert main(["compare", "--in-vitro", str(vitro), "--in-silico", *runs, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "contact_length_um" in err[0]
    # a run in simulation units needs --length-scale
    good = tmp_path / "g.csv"
    pd.DataFrame({"fusion_type": ["low"] * 2, "doublet_length_um": [1.0, 2.0], "doublet_width_um": [1.0, 2.0],
                  "contact_length_um": [1.0, 2.0]}).to_csv(good)
    sim = make_run(tmp_path / "sim", [sy.doublet_ball_cloud(1.0, 20.0, 0.1, 0.1)])
    assert main(["analyze", str(sim), "--particle-radius", "0.1", "--every", "1", "-q"]) == 0
    assert main(["compare", "--in-vitro", str(good), "--in-silico", str(sim), "--out", str(tmp_path / "o")]) == 2
    assert "--length-scale" in capsys.readouterr().err
    assert main(["compare", "--in-vitro", str(good), "--in-silico", str(sim), "--out", str(tmp_path / "o"),
                 "--length-scale", "150", "-q"]) == 0


def test_compare_types_and_csv_inputs(tmp_path, make_run):
    runs = _runs(tmp_path, [(20.0,), (22.0,), (40.0,)], make_run)
    csvs = [str(tmp_path / f"run{k}" / "morphology.csv") for k in range(3)]
    vitro = tmp_path / "v.csv"
    t = sy.truth(100.0, 30.0)
    pd.DataFrame({"fusion_type": ["medium"] * 3, "doublet_length_um": [t["length"]] * 3,
                  "doublet_width_um": [t["width"], t["width"] + 1, t["width"] - 1],
                  "contact_length_um": [t["contact"]] * 3}).to_csv(vitro, index=False)
    out = tmp_path / "o"
    assert main(["compare", "--in-vitro", str(vitro), "--in-silico", *csvs[:2], runs[2],
                 "--in-silico-types", "medium", "medium", "Medium", "--out", str(out), "-q"]) == 0
    table = pd.read_csv(out / "comparison.csv")
    assert set(table["fusion_type"]) == {"medium"} and (table["n_in_silico"] == 3).all()
    # the in-vitro lengths are all equal: said in the note, without scipy's precision-loss warning
    note = table.loc[table.variable == "doublet_length_um", "note"].iloc[0]
    assert note.startswith("in-vitro sample is constant")
    assert main(["compare", "--in-vitro", str(vitro), "--in-silico", *runs, "--in-silico-types", "low",
                 "--out", str(out), "--force", "-q"]) == 2
    assert main(["compare", "--in-vitro", str(vitro), "--in-silico", *runs, "--in-silico-types", "low", "x",
                 "high", "--out", str(out), "--force", "-q"]) == 2


def test_compare_analyses_only_the_sampled_frame(tmp_path, make_run, monkeypatch, capsys):
    """A run without morphology.csv is analysed in memory: with --sample last, its last frame alone."""
    from spherofuse.analysis import morphology
    from spherofuse.analysis.stats import in_silico_samples

    units = {"system": "physical", "length_um": 100.0, "time_h": 1.0, "stress_pa": 1.0}
    run = tmp_path / "run"
    make_run(run, [sy.doublet_ball_cloud(1.0, th, 0.1, 0.1) for th in (20.0, 45.0, 70.0)], units=units)
    seen = []
    real = morphology.analyze_frame

    def counting(points, *args, **kwargs):
        seen.append(len(points))
        return real(points, *args, **kwargs)

    monkeypatch.setattr(morphology, "analyze_frame", counting)
    opts = morphology.AnalyzeOptions(particle_radius=0.1)
    last = in_silico_samples([str(run)], sample="last", analyze_options=opts, progress=True)
    assert len(seen) == 1 and len(last) == 1 and int(last["frame"].iloc[0]) == 2
    assert last["fusion_type"].iloc[0] == "complete"
    assert "compare (last frame of each run)" in capsys.readouterr().err        # the progress bar
    seen.clear()
    every = in_silico_samples([str(run)], sample="all", analyze_options=opts)
    assert len(seen) == 3 and list(every["fusion_type"]) == ["low", "medium", "complete"]
    # the last frame's sample is the one the full analysis gives
    assert last.iloc[0]["doublet_length_um"] == pytest.approx(every.iloc[-1]["doublet_length_um"])


def _vitro(path, **overrides):
    cols = {"fusion_type": ["low", "medium", "complete"], "doublet_length_um": [300.0, 280.0, 250.0],
            "doublet_width_um": [150.0, 160.0, 170.0], "contact_length_um": [60.0, 100.0, 140.0]}
    cols.update(overrides)
    pd.DataFrame(cols).to_csv(path, index=False)
    return path


@pytest.mark.parametrize(("overrides", "words"), [
    ({"doublet_length_um": [300.0, 1e308, 250.0]}, ("doublet_length_um", "data row 2", "1e+308")),
    ({"doublet_width_um": [150.0, 160.0, -1e308]}, ("doublet_width_um", "data row 3")),
    ({"contact_length_um": [-5.0, 100.0, 140.0]}, ("contact_length_um", "data row 1", "-5")),
    ({"contact_length_um": [60.0, 0.0, 140.0]}, ("contact_length_um", "data row 2", "> 0")),
    ({"fusion_type": ["low", "wild", "complete"]}, ("fusion_type", "'wild'", "data row 2", "none, low")),
    ({"fusion_type": ["=cmd|' /C calc'!A0", "low", "low"]}, ("fusion_type", "data row 1", "=cmd")),
])
def test_in_vitro_values_outside_the_allowed_are_refused(tmp_path, overrides, words):
    with pytest.raises(InputError) as exc:
        read_in_vitro(_vitro(tmp_path / "v.csv", **overrides))
    assert all(w in str(exc.value) for w in words), str(exc.value)
    ok = read_in_vitro(_vitro(tmp_path / "ok.csv", fusion_type=["Low fusion", "medium", "complete"]))
    assert list(ok["fusion_type"]) == ["low", "medium", "complete"]


def test_in_vitro_row_count_is_bounded(tmp_path, monkeypatch):
    import time

    from spherofuse.analysis import stats as st

    p = tmp_path / "big.csv"
    n = st.MAX_IN_VITRO_ROWS + 1
    pd.DataFrame({"fusion_type": ["low"] * n, "doublet_length_um": np.full(n, 300.0),
                  "doublet_width_um": np.full(n, 150.0), "contact_length_um": np.full(n, 60.0)}).to_csv(p)
    start = time.perf_counter()
    with pytest.raises(InputError, match=f"more than {st.MAX_IN_VITRO_ROWS} rows"):
        read_in_vitro(p)
    assert time.perf_counter() - start < 20  # a refusal, not an analysis (loaded machine: generous)
    monkeypatch.setattr(st, "MAX_IN_VITRO_ROWS", n)
    assert len(read_in_vitro(p)) == n


def test_compare_extreme_in_vitro_is_one_line_and_writes_nothing(tmp_path, capsys, make_run):
    runs = _runs(tmp_path, [(20.0,), (22.0,)], make_run)
    vitro = _vitro(tmp_path / "v.csv", doublet_length_um=[1e308, -1e308, 250.0])
    out = tmp_path / "o"
    assert main(["compare", "--in-vitro", str(vitro), "--in-silico", *runs, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "doublet_length_um" in err[0] and "data row 1" in err[0], err
    assert not out.exists()


def test_compare_names_the_missing_silhouette(tmp_path, capsys, make_run):
    sim = make_run(tmp_path / "sim", [sy.doublet_ball_cloud(1.0, 20.0, 0.1, 0.1)])
    assert main(["analyze", str(sim), "--particle-radius", "0.1", "--every", "1", "--no-silhouette", "-q"]) == 0
    vitro = _vitro(tmp_path / "v.csv")
    args = ["compare", "--in-vitro", str(vitro), "--in-silico", str(sim), "--length-scale", "300", "-q"]
    assert main([*args, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no silhouette measures" in err[0] and "--source 3d" in err[0], err
    assert "physical units" not in err[0]
    assert main([*args, "--source", "3d", "--out", str(tmp_path / "o3")]) == 0


def test_in_vitro_skips_measure_rows_of_one_body(tmp_path):
    """``measure`` writes one body (no neck) as ``bodies`` 1, class ``single``: not a doublet, so not a sample."""
    p = tmp_path / "m.csv"
    pd.DataFrame({"status": ["ok", "ok", "ok"], "bodies": [2, 1, 2], "doublet_length_um": [500.0, 300.0, 520.0],
                  "doublet_width_um": [300.0, 300.0, 310.0], "contact_length_um": [150.0, np.nan, 200.0],
                  "fusion_class": ["medium", "single", "medium"]}).to_csv(p, index=False)
    df = read_in_vitro(p)
    assert len(df) == 2 and set(df["fusion_type"]) == {"medium"}
    pd.DataFrame({"status": ["ok"], "bodies": [1], "doublet_length_um": [300.0], "doublet_width_um": [300.0],
                  "contact_length_um": [np.nan], "fusion_class": ["single"]}).to_csv(p, index=False)
    with pytest.raises(InputError, match="no measurement rows"):
        read_in_vitro(p)
