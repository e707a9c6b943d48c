"""In-vitro versus in-silico comparison (``spherofuse compare``): the paper's table 5 and figure 21.

Per fusion type and morphological variable: Welch's two-sample t-test (unequal variances) of
``H0: mu_in-vitro = mu_in-silico`` with the means, standard deviations (ddof 1) and sizes of both samples,
t, Welch–Satterthwaite degrees of freedom, two-sided p and a significance flag; Hedges' g (bias-corrected
standardised mean difference, pooled SD) as effect size; and the Mann–Whitney U test (two-sided) as the
rank-based alternative.  All tests are scipy's (``scipy.stats.ttest_ind(equal_var=False)``,
``scipy.stats.mannwhitneyu``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from .profile import FUSION_CLASSES

#: The paper's three variables: in-vitro column (µm) and label.
VARIABLES = (
    ("doublet_length_um", "Doublet length"),
    ("doublet_width_um", "Doublet width"),
    ("contact_length_um", "Doublet contact length"),
)

#: The most measurement rows an in-vitro table may hold (a microscopy study has tens to thousands).
MAX_IN_VITRO_ROWS = 100_000
#: The largest length (µm) taken as a measurement: a metre; beyond is a unit or typing error.
MAX_IN_VITRO_LENGTH_UM = 1e12


def stars(p: float, alpha: float = 0.05) -> str:
    """Significance flag as in the paper's table 5: ``ns`` or ``*`` (p < alpha), ``**`` (< 0.01), ``***``."""
    if not np.isfinite(p):
        return ""
    if p < 0.001 and alpha >= 0.001:
        return "***"
    if p < 0.01 and alpha >= 0.01:
        return "**"
    if p < alpha:
        return "*"
    return "ns"


def hedges_g(x: np.ndarray, y: np.ndarray) -> float:
    """Hedges' g of ``x`` minus ``y``: Cohen's d with pooled SD times ``1 - 3 / (4 (n1 + n2) - 9)``."""
    n1, n2 = len(x), len(y)
    if n1 < 2 or n2 < 2:
        return float("nan")
    sp = math.sqrt(((n1 - 1) * np.var(x, ddof=1) + (n2 - 1) * np.var(y, ddof=1)) / (n1 + n2 - 2))
    if sp == 0:
        return float("nan")
    d = (np.mean(x) - np.mean(y)) / sp
    return float(d * (1 - 3 / (4 * (n1 + n2) - 9)))


def compare_samples(x, y, alpha: float = 0.05) -> dict:
    """Welch t-test, Hedges' g and Mann–Whitney U of in-vitro sample ``x`` against in-silico sample ``y``."""
    from scipy import stats

    x = np.asarray(x, float)
    y = np.asarray(y, float)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    out = {"n_in_vitro": len(x), "mean_in_vitro": float(np.mean(x)) if len(x) else np.nan,
           "sd_in_vitro": float(np.std(x, ddof=1)) if len(x) > 1 else np.nan,
           "n_in_silico": len(y), "mean_in_silico": float(np.mean(y)) if len(y) else np.nan,
           "sd_in_silico": float(np.std(y, ddof=1)) if len(y) > 1 else np.nan,
           "t": np.nan, "df": np.nan, "p_value": np.nan, "significant": "", "stars": "",
           "hedges_g": np.nan, "mannwhitney_u": np.nan, "mannwhitney_p": np.nan, "note": ""}
    if len(x) < 2 or len(y) < 2:
        out["note"] = "fewer than 2 values on one side: no test"
        return out
    if np.var(x) == 0 and np.var(y) == 0:
        out["note"] = "both samples are constant: no t-test"
    else:
        import warnings

        constant = [name for name, v in (("in-vitro", x), ("in-silico", y)) if np.ptp(v) == 0]
        with warnings.catch_warnings():
            # a constant sample is exact, not a loss of precision: scipy's warning says nothing the note does not
            if constant:
                warnings.filterwarnings("ignore", "Precision loss occurred", RuntimeWarning)
                out["note"] = f"{constant[0]} sample is constant: the t-test rests on the other's variance"
            res = stats.ttest_ind(x, y, equal_var=False)
        v1, v2 = np.var(x, ddof=1) / len(x), np.var(y, ddof=1) / len(y)
        out["t"] = float(res.statistic)
        out["df"] = float((v1 + v2) ** 2 / (v1 ** 2 / (len(x) - 1) + v2 ** 2 / (len(y) - 1)))
        out["p_value"] = float(res.pvalue)
        out["significant"] = bool(res.pvalue < alpha)
        out["stars"] = stars(float(res.pvalue), alpha)
    out["hedges_g"] = hedges_g(x, y)
    mw = stats.mannwhitneyu(x, y, alternative="two-sided")
    out["mannwhitney_u"] = float(mw.statistic)
    out["mannwhitney_p"] = float(mw.pvalue)
    return out


def read_in_vitro(path: str | os.PathLike, variables=VARIABLES):
    """Read an in-vitro measurement table; returns a DataFrame with ``fusion_type`` and the variables.

    The table needs the variable columns (µm) and a ``fusion_type`` column (``fusion_class``, as written by
    ``measure``, is used when ``fusion_type`` is absent).  Rows whose ``status`` is not ``ok``, and ``measure``'s
    rows of one body (``bodies`` 1: no neck, not a doublet), are skipped.
    Every fusion type must be one of ``FUSION_CLASSES`` ("... fusion" and capitals are accepted) and every
    length a positive number of µm up to ``MAX_IN_VITRO_LENGTH_UM`` (blank for missing).

    Raises
    ------
    InputError
        If the file is missing or unreadable or holds more than ``MAX_IN_VITRO_ROWS`` rows, a required column
        is missing, or a value is not allowed (column and data row named).
    """
    import pandas as pd

    from ..io.files import MAX_TEXT_INPUT_BYTES, input_file

    path = input_file(path, "in_vitro")  # a FIFO or device is refused unread
    if path.stat().st_size > MAX_TEXT_INPUT_BYTES:
        raise InputError(f"in_vitro: {path} is larger than {MAX_TEXT_INPUT_BYTES / 1e6:.3g} MB")
    try:
        # one row more than allowed is enough to refuse, and a huge table is not parsed to the end first
        df = pd.read_csv(path, nrows=MAX_IN_VITRO_ROWS + 1)
    except Exception as exc:
        raise InputError(f"in_vitro: {path} is not a readable CSV ({str(exc).splitlines()[0][:100]})") from None
    if len(df) > MAX_IN_VITRO_ROWS:
        raise InputError(f"in_vitro: {path.name} holds more than {MAX_IN_VITRO_ROWS} rows; allowed at most "
                         f"{MAX_IN_VITRO_ROWS} measurements")
    if "fusion_type" not in df.columns:
        if "fusion_class" in df.columns:
            df["fusion_type"] = df["fusion_class"]
        else:
            raise InputError(f"in_vitro: {path.name} lacks the column 'fusion_type' (or 'fusion_class'); "
                             f"allowed values: {', '.join(FUSION_CLASSES)}")
    for col, _ in variables:
        if col not in df.columns:
            raise InputError(f"in_vitro: {path.name} lacks the required column '{col}'")
    if "status" in df.columns:
        df = df[df["status"].astype(str) == "ok"]
    if "bodies" in df.columns:      # measure's rows of one body (no neck): not a doublet, no fusion type
        df = df[pd.to_numeric(df["bodies"], errors="coerce") != 1]
    df = df.copy()
    if len(df) == 0:
        raise InputError(f"in_vitro: {path.name} holds no measurement rows (a header only, or no row with "
                         "status ok)")
    usable = False
    for col, _ in variables:
        values = pd.to_numeric(df[col], errors="coerce")
        text = df[col].astype(str).str.strip()
        bad = values.isna() & df[col].notna() & (text != "") & (text.str.lower() != "nan")
        if bad.any():
            row = int(bad.to_numpy().nonzero()[0][0])
            raise InputError(f"in_vitro: {path.name} column '{col}' holds {str(df[col].iloc[row])[:30]!r} (data "
                             f"row {row + 1}); allowed numbers in µm (blank for missing)")
        if np.isinf(values).any():
            raise InputError(f"in_vitro: {path.name} column '{col}' holds an infinite value")
        out_of_range = values.notna() & ~((values > 0) & (values <= MAX_IN_VITRO_LENGTH_UM))
        if out_of_range.any():
            row = int(out_of_range.to_numpy().nonzero()[0][0])
            raise InputError(f"in_vitro: {path.name} column '{col}' holds {values.iloc[row]:.6g} (data row "
                             f"{int(df.index[row]) + 1}); allowed lengths in µm > 0 and <= "
                             f"{MAX_IN_VITRO_LENGTH_UM:g} (blank for missing)")
        df[col] = values
        usable = usable or bool(values.notna().any())
    if not usable:
        raise InputError(f"in_vitro: {path.name} holds no number in {', '.join(c for c, _ in variables)} "
                         "(every value is blank or NaN)")
    types = df["fusion_type"].astype(str).str.strip().str.lower().str.replace(" fusion", "")
    unknown = ~types.isin(FUSION_CLASSES)
    if unknown.any():
        # refused, not carried into comparison.csv: an arbitrary cell (a "=cmd|..." formula) is not a type
        row = int(unknown.to_numpy().nonzero()[0][0])
        raise InputError(f"in_vitro: {path.name} column 'fusion_type' holds "
                         f"{str(df['fusion_type'].iloc[row])[:30]!r} (data row {int(df.index[row]) + 1}); "
                         f"allowed {', '.join(FUSION_CLASSES)}")
    df["fusion_type"] = types
    return df


def in_silico_samples(run_dirs, *, source: str = "silhouette", sample: str = "last",
                      length_scale: float | None = None, variables=VARIABLES, analyze_options=None,
                      types: list[str] | None = None, progress: bool = False):
    """One sample per run (its last frame) or per frame (``sample='all'``), with fusion type and variables.

    ``source`` picks the silhouette measures (as a microscope sees the construct; default) or the 3D ones.
    Each entry of ``run_dirs`` is a run folder (its ``morphology.csv``, or analysed in memory when absent)
    or a morphology CSV file.  Lengths come from the ``_um`` columns (physical units), or from the
    simulation-unit columns times ``length_scale`` (µm per simulation length).  ``types`` (one per run)
    replaces the measured fusion class of each run's samples.  A run folder without ``morphology.csv`` is
    analysed in memory, only its last frame when ``sample='last'``; ``progress`` shows a bar over the runs.
    """
    if types is not None and len(types) != len(run_dirs):
        raise InputError(f"types: {len(types)} types for {len(run_dirs)} runs; give one per run")
    if types is not None:
        bad = [t for t in types if t.strip().lower() not in FUSION_CLASSES]
        if bad:
            raise InputError(f"types: {', '.join(bad)}; allowed {', '.join(FUSION_CLASSES)}")
    import pandas as pd

    from .morphology import add_physical_columns, analyze_run

    if source not in ("silhouette", "3d"):
        raise InputError(f"source: {source!r}; allowed silhouette, 3d")
    if sample not in ("last", "all"):
        raise InputError(f"sample: {sample!r}; allowed last, all")
    from ..progress import progress_bar as tqdm

    rows = []
    bar = tqdm(run_dirs, desc=f"compare ({sample} frame{'' if sample == 'last' else 's'} of each run)",
               unit="run", disable=not progress, leave=False)
    for n_run, rd in enumerate(bar):
        rd = Path(rd)
        csv = rd if rd.is_file() else rd / "morphology.csv"
        if not rd.exists():
            raise InputError(f"run_dirs: {rd} does not exist")
        if csv.exists():
            from ..io.files import input_file

            input_file(csv, "run_dirs")  # a FIFO or device would block for ever
            try:
                mdf = pd.read_csv(csv)
            except Exception as exc:
                raise InputError(f"run_dirs: {csv} is not a readable CSV ({str(exc).splitlines()[0][:100]})") from None
        else:
            mdf = analyze_run(rd, analyze_options, frames=[-1] if sample == "last" else None)
        if len(mdf) == 0:
            raise InputError(f"run_dirs: {rd} has no analysed frames")
        if length_scale is not None:
            mdf = add_physical_columns(mdf.drop(columns=[c for c in mdf.columns if c.endswith("_um")]),
                                       {"system": "physical", "length_um": length_scale, "time_h": 1.0})
        pre = "silhouette_" if source == "silhouette" else ""
        prefixes = [""]
        if not any("doublet_length" in c and not c.startswith("pair_") for c in mdf.columns):
            # more than two spheroids: every touching pair is a sample
            prefixes = sorted({c[: c.index("_doublet_length")] + "_" for c in mdf.columns
                               if c.startswith("pair_") and c.endswith("_doublet_length")})
            if not prefixes:
                raise InputError(f"run_dirs: {rd} has no doublet or pair measures")
        picked = mdf.iloc[[-1]] if sample == "last" else mdf
        for p in prefixes:
            cls_col = p + pre + "fusion_class"
            for col, _ in variables:
                need = p + pre + col
                if need not in mdf.columns:
                    raise InputError(_missing_measure(rd, mdf, need, p + pre, length_scale))
            for _, r in picked.iterrows():
                ftype = types[n_run].strip().lower() if types is not None else str(r.get(cls_col, ""))
                row = {"run": str(rd), "frame": r.get("frame", np.nan), "fusion_type": ftype}
                for col, _ in variables:
                    row[col] = r[p + pre + col]
                rows.append(row)
    return pd.DataFrame(rows)


def _missing_measure(rd: Path, mdf, need: str, prefix: str, length_scale) -> str:
    """What a run's morphology lacks for ``need``, named by its cause (no silhouette, no units, no column)."""
    if prefix.endswith("silhouette_") and not any(c.startswith(prefix) for c in mdf.columns):
        return (f"run_dirs: {rd.name}'s morphology has no silhouette measures ('{need}'): it was analysed "
                "without the silhouette; use source=3d or re-run `spherofuse analyze` with the silhouette")
    unit_free = need[: -len("_um")] if need.endswith("_um") else None
    if unit_free is not None and length_scale is None and unit_free in mdf.columns:
        return (f"run_dirs: {rd.name}'s morphology lacks '{need}' (the run has no physical units: pass "
                "length_scale=UM_PER_UNIT)")
    return f"run_dirs: {rd.name}'s morphology lacks '{need}'" + (
        f" (nor '{unit_free}' to scale)" if unit_free is not None and length_scale is not None else "")


def compare_tables(vitro, silico, variables=VARIABLES, alpha: float = 0.05):
    """The comparison table: one row per (fusion type, variable) present on either side."""
    import pandas as pd

    types = [t for t in FUSION_CLASSES if t in set(vitro["fusion_type"]) | set(silico["fusion_type"])]
    extra = sorted((set(vitro["fusion_type"]) | set(silico["fusion_type"])) - set(FUSION_CLASSES) - {""})
    rows = []
    for t in types + extra:
        for col, label in variables:
            x = pd.to_numeric(vitro.loc[vitro["fusion_type"] == t, col], errors="coerce")
            y = pd.to_numeric(silico.loc[silico["fusion_type"] == t, col], errors="coerce")
            r = {"fusion_type": t, "variable": col, "label": label}
            r.update(compare_samples(x.to_numpy(), y.to_numpy(), alpha))
            rows.append(r)
    return pd.DataFrame(rows)


def to_markdown(table, alpha: float = 0.05) -> str:
    """Table 5 as Markdown (means ± SD, n, Welch t and p with flag, Hedges' g, Mann–Whitney U and p)."""
    def f(v, nd=4):
        return "–" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.{nd}g}"

    lines = [f"Welch two-sample t-tests, H0: mu_in-vitro = mu_in-silico (alpha = {alpha:g}; ns: not "
             "significant)", "",
             "| Type of fusion | Variable | in vitro mean ± SD (n) | in silico mean ± SD (n) | t | df | p-value "
             "| Hedges' g | Mann–Whitney U | U p-value |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for _, r in table.iterrows():
        p = f(r["p_value"]) + (f" ({r['stars']})" if r["stars"] else "")
        lines.append(
            f"| {r['fusion_type']} | {r['label']} | {f(r['mean_in_vitro'])} ± {f(r['sd_in_vitro'])} "
            f"({r['n_in_vitro']}) | {f(r['mean_in_silico'])} ± {f(r['sd_in_silico'])} ({r['n_in_silico']}) | "
            f"{f(r['t'])} | {f(r['df'])} | {p or r['note']} | {f(r['hedges_g'])} | {f(r['mannwhitney_u'])} | "
            f"{f(r['mannwhitney_p'])} |")
    return "\n".join(lines) + "\n"
