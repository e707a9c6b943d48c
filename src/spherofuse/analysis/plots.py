"""Figures: morphology time series (``spherofuse plot``; paper figures 22 and 23) and the in-vitro/in-silico
box plots (``spherofuse compare``; figure 21).  Matplotlib with the Agg backend (no display needed)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..io.files import atomic_path


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, out: Path, stem: str, formats=("png", "svg")) -> list[Path]:
    written = []
    for ext in formats:
        final = out / f"{stem}.{ext}"
        with atomic_path(final) as tmp:
            fig.savefig(tmp, format=ext, dpi=130, bbox_inches="tight")
        written.append(final)
    return written


def _series(df, names: list[str], units: str):
    """Pick the physical (``_um``) column when present, else the simulation-unit one."""
    out = []
    for n in names:
        col = n + units if units and (n + units) in df.columns else n
        if col in df.columns and np.isfinite(df[col].astype(float)).any():
            out.append(col)
    return out


def _finish(fig, ax, out: Path, stem: str, formats, skipped: list | None, fontsize: float = 8) -> list[Path]:
    """Save a panel with its legend, or, when nothing was drawn on it (no data for this run), skip it."""
    plt = _plt()
    if not any(np.isfinite(np.asarray(line.get_ydata(), float)).any() for line in ax.get_lines()):
        plt.close(fig)
        if skipped is not None:
            skipped.append(stem)
        return []
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=fontsize, framealpha=0.6)  # see-through: where no corner is free the curves show
    written = _save(fig, out, stem, formats)
    plt.close(fig)
    return written


def time_series(df, out: str | os.PathLike, title: str = "", formats=("png", "svg"),
                skipped: list | None = None) -> list[Path]:
    """Draw sin^2(theta), mean density, length/width/contact, volume/area and the fused body against time.

    ``df`` is a morphology table (``analyze``); physical columns (``time_h``, ``_um``) are used when present.
    The fused-body panel (``body``) draws the engine's ``body_volume_ratio`` and ``overlap_fraction``
    (metrics.csv, merged by frame: :func:`add_engine_metrics`).  A plot with no data for this run (sin^2(theta)
    and the doublet lengths of a single spheroid, the body panel of a table without those columns) is not
    written; its name is appended to ``skipped`` when given.  Returns the files written.
    """
    plt = _plt()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    phys = "time_h" in df.columns
    t = df["time_h"] if phys else df["time"]
    tlabel = "time (h)" if phys else "time (simulation units)"
    lu = "µm" if phys else "sim. units"
    pairs = sorted({c[: c.index("_doublet_length")] + "_" for c in df.columns
                    if c.startswith("pair_") and c.endswith("_doublet_length")})
    prefixes = [""] if "doublet_length" in df.columns else pairs
    written = []

    fig, ax = plt.subplots(figsize=(6, 4))
    for p in prefixes:
        for src, ls in (("", "-"), ("silhouette_", "--")):
            col = p + src + "sin2_theta"
            if col in df.columns:
                ax.plot(t, df[col].astype(float), ls, label=(p.rstrip("_") + " " if p else "") +
                        ("3D" if not src else "silhouette"))
    ax.set_xlabel(tlabel)
    ax.set_ylabel("sin²θ = (neck radius / spheroid radius)²")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title((title + ": " if title else "") + "fusion dynamics (fig. 22)")
    written += _finish(fig, ax, out, "sin2_theta", formats, skipped)

    fig, ax = plt.subplots(figsize=(6, 4))
    if "mean_density" in df.columns and np.isfinite(df["mean_density"].astype(float)).any():
        # the SPH kernel sum: below the rest density where the free surface leaves a kernel part empty
        ax.plot(t, df["mean_density"], label="mean particle density (SPH sum; surface kernels part empty)")
    if "bulk_density" in df.columns and np.isfinite(df["bulk_density"].astype(float)).any():
        ax.plot(t, df["bulk_density"], "--", label="mass / volume")
    ax.set_xlabel(tlabel)
    ax.set_ylabel("density (simulation units)")
    ax.set_title((title + ": " if title else "") + "mean density (fig. 23)")
    written += _finish(fig, ax, out, "mean_density", formats, skipped)

    fig, ax = plt.subplots(figsize=(6, 4))
    for p in prefixes:
        for col in _series(df, [p + n for n in ("doublet_length", "doublet_width", "contact_length")],
                           "_um" if phys else ""):
            ax.plot(t, df[col], label=col.replace("_um", ""))
        for col in _series(df, [p + "silhouette_" + n for n in ("doublet_length", "doublet_width",
                                                                  "contact_length")], "_um" if phys else ""):
            ax.plot(t, df[col], ":", label=col.replace("_um", ""))
    ax.set_xlabel(tlabel)
    ax.set_ylabel(f"length ({lu})")
    ax.set_title((title + ": " if title else "") + "doublet length, width, contact")
    written += _finish(fig, ax, out, "dimensions", formats, skipped, fontsize=7)

    fig, ax1 = plt.subplots(figsize=(6, 4))
    vcol = "volume_um3" if phys and "volume_um3" in df.columns else "volume"
    acol = "area_um2" if phys and "area_um2" in df.columns else "area"
    ax1.plot(t, df[vcol], color="C0", label="volume")
    ax1.set_ylabel(f"volume ({'µm³' if phys else 'sim. units'})", color="C0")
    ax2 = ax1.twinx()
    ax2.plot(t, df[acol], color="C3", label="area")
    ax2.set_ylabel(f"area ({'µm²' if phys else 'sim. units'})", color="C3")
    ax1.set_xlabel(tlabel)
    ax1.set_title((title + ": " if title else "") + "volume and area")
    if np.isfinite(df[vcol].astype(float)).any() or np.isfinite(df[acol].astype(float)).any():
        written += _save(fig, out, "volume_area", formats)
    elif skipped is not None:
        skipped.append("volume_area")
    plt.close(fig)

    # the fused body (issue 11): its volume over the start and the share of particles inside another spheroid
    fig, ax1 = plt.subplots(figsize=(6, 4))
    drawn = False
    if "body_volume_ratio" in df.columns and np.isfinite(df["body_volume_ratio"].astype(float)).any():
        ax1.plot(t, df["body_volume_ratio"].astype(float), color="C0", label="body volume / start")
        drawn = True
    ax1.set_ylabel("fused body volume / start (engine, particle kernels)", color="C0")
    ax2 = ax1.twinx()
    if "overlap_fraction" in df.columns and np.isfinite(df["overlap_fraction"].astype(float)).any():
        # drawn over the axis (thick, unclipped): an overlap of 0 in every frame, the usual solid run, lies on it
        ax2.plot(t, 100.0 * df["overlap_fraction"].astype(float), color="C3", label="inside another spheroid",
                 lw=2.5, clip_on=False, zorder=5)
        drawn = True
    if "overlap_fraction" in df.columns:
        # a share from 0 (matplotlib's margin would show negative percent); at least 0-2 %, the bound,
        # so a zero line reads as zero and not as a curve on an empty scale
        top = np.nanmax(100.0 * df["overlap_fraction"].astype(float).to_numpy(), initial=0.0)
        ax2.set_ylim(0.0, max(2.0, 1.1 * top))
    ax2.set_ylabel("particles inside another spheroid (%)", color="C3")
    ax1.set_xlabel(tlabel)
    handles = ax1.get_lines() + ax2.get_lines()  # one legend for both axes (an overlap of 0 lies on the axis)
    if handles:
        ax1.legend(handles, [h.get_label() for h in handles], loc="best", fontsize=8)
    ax1.set_title((title + ": " if title else "") + "fused body: volume and overlap")
    if drawn:
        written += _save(fig, out, "body", formats)
    elif skipped is not None:
        skipped.append("body")
    plt.close(fig)
    return written


#: The engine's fused-body columns of metrics.csv that ``plot`` draws (docs/formats.md).
BODY_COLUMNS = ("body_volume_ratio", "overlap_fraction")


def add_engine_metrics(df, metrics_csv, notes: list | None = None):
    """``df`` (a morphology table) with the fused-body columns of ``metrics_csv`` added by frame.

    A missing or unreadable metrics file, or one without the columns (a run of an older engine), adds nothing;
    values that are not numbers are left out (NaN).  Why a column is missing or incomplete is appended to
    ``notes`` when given, as ``(text, defect)``: one line naming the file and the column, and whether it is a
    defect of the file (unreadable, empty, values that are not numbers) rather than a run that has no such
    metrics (no file, or an older engine's without the columns).
    """
    import pandas as pd

    def note(text: str, defect: bool = True) -> None:
        if notes is not None:
            notes.append((f"{path.name} {text}", defect))

    path = Path(metrics_csv)
    if "frame" not in df.columns:
        return df
    if not path.exists():
        note("not found", defect=False)
        return df
    if not path.is_file():
        note("is not a regular file")
        return df
    try:
        m = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        note("is empty")
        return df
    except (ValueError, OSError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        note(f"is not a readable CSV ({str(exc).splitlines()[0][:100] if str(exc).strip() else type(exc).__name__})")
        return df
    if "frame" not in m.columns:
        note("lacks the column 'frame'")
        return df
    if len(m) == 0:
        note("holds no rows")
        return df
    frames = pd.to_numeric(m["frame"], errors="coerce")
    df = df.copy()
    for col in BODY_COLUMNS:
        if col in df.columns:
            continue
        if col not in m.columns:
            note(f"lacks the column '{col}'", defect=False)
            continue
        values = pd.to_numeric(m[col], errors="coerce")
        bad = values.isna() & m[col].notna()
        if bad.any():
            note(f"column '{col}' holds {int(bad.sum())} value(s) that are not numbers (first "
                 f"{str(m[col][bad].iloc[0])!r}): left out")
        elif values.isna().all():
            note(f"column '{col}' is empty")
        ok = frames.notna()
        df[col] = df["frame"].map(dict(zip(frames[ok], values[ok], strict=True)))
        missing = int(df[col].isna().sum())
        if 0 < missing < len(df) and values.notna().any() and not bad.any():
            note(f"column '{col}' has no value for {missing} of {len(df)} frame(s)")
    return df


def box_plots(vitro, silico, variables, out: str | os.PathLike, formats=("png", "svg")) -> list[Path]:
    """Figure 21: per variable, box plots of in-vitro and in-silico values for each fusion type."""
    from .profile import FUSION_CLASSES

    plt = _plt()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    types = [t for t in FUSION_CLASSES if t in set(vitro["fusion_type"]) | set(silico["fusion_type"])]
    fig, axes = plt.subplots(1, len(variables), figsize=(4.2 * len(variables), 4), squeeze=False)
    for ax, (col, label) in zip(axes[0], variables, strict=True):
        data, pos, colors = [], [], []
        for k, t in enumerate(types):
            for j, (df, c) in enumerate(((vitro, "#4c72b0"), (silico, "#dd8452"))):
                v = df.loc[df["fusion_type"] == t, col].astype(float).to_numpy()
                v = v[np.isfinite(v)]
                data.append(v if len(v) else np.array([np.nan]))
                pos.append(3 * k + j)
                colors.append(c)
        bp = ax.boxplot(data, positions=pos, widths=0.8, patch_artist=True, showfliers=False)  # points drawn below
        for patch, c in zip(bp["boxes"], colors, strict=True):
            patch.set_facecolor(c)
            patch.set_alpha(0.75)
        for x, v in zip(pos, data, strict=True):
            ax.plot(np.full(len(v), x) + np.random.default_rng(x).uniform(-0.15, 0.15, len(v)), v, ".",
                    color="k", ms=3, alpha=0.6)
        ax.set_xticks([3 * k + 0.5 for k in range(len(types))])
        ax.set_xticklabels(types)
        ax.set_title(label)
        ax.set_ylabel("µm")
    handles = [plt.Rectangle((0, 0), 1, 1, color="#4c72b0", alpha=0.75),
               plt.Rectangle((0, 0), 1, 1, color="#dd8452", alpha=0.75)]
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.legend(handles, ["in vitro", "in silico"], loc="lower center", ncol=2, frameon=False)
    written = _save(fig, out, "boxplots", formats)
    plt.close(fig)
    return written
