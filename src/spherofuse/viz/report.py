"""``spherofuse report``: one self-contained HTML page of a run.

The page holds the scenario table, the spheroids, the provenance (versions, commit, seed), an interactive 3D
animation of the particles (and of the surface meshes when ``RUN_DIR/surfaces`` has them) and the time-series
plots of ``metrics.csv``, ``morphology.csv`` and ``surface_metrics.csv``.  Everything — data, script
(``assets/viewer.js``, written for this package, no third-party library) and style — is inside the file, so it
opens offline.  Particle positions and fields are stored as base64 uint16 quantised over their range (error at
most 1/131070 of the range, far below a pixel); meshes of evenly picked frames fit a size budget.

The same payload (:func:`build_payload`) feeds ``spherofuse view``, which serves it from a local server.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import platform
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InputError, SpherofuseError
from ..fusion import FUSION_CLASSES
from .scene import (
    CAMERA_PRESETS,
    COLORMAPS,
    RunData,
    check_choice,
    colormap_table,
    load_mesh,
    spheroid_colours,
)

TABLE_FILES = ("metrics.csv", "morphology.csv", "surface_metrics.csv")
#: What every report page holds near its top (``assets/page.html``): ``force`` replaces only such a file.
REPORT_SIGNATURE = b'<meta name="generator" content="spherofuse'
#: Largest embedded-mesh budget (MB): a page a browser still opens.
MAX_MESH_MB = 4096.0
_MAX_PLOT_ROWS = 2000


# ------------------------------------------------------------------ encoding
def encode(arr: np.ndarray, dtype: str) -> dict:
    """Base64 of ``arr`` as little-endian ``dtype`` (u16, u32, i32, f32)."""
    np_dtype = {"u16": "<u2", "u32": "<u4", "i32": "<i4", "f32": "<f4"}[dtype]
    data = np.ascontiguousarray(arr, dtype=np_dtype).tobytes()
    return {"dtype": dtype, "data": base64.b64encode(data).decode("ascii")}


def quantise(arr: np.ndarray, comp: int = 1) -> dict:
    """uint16 quantisation of ``arr`` over its finite range, per component (last axis of size ``comp``)."""
    a = np.asarray(arr, dtype=np.float64).reshape(-1, comp)
    finite = np.isfinite(a)
    lo = np.array([a[finite[:, c], c].min() if finite[:, c].any() else 0.0 for c in range(comp)])
    hi = np.array([a[finite[:, c], c].max() if finite[:, c].any() else 1.0 for c in range(comp)])
    span = np.where(hi > lo, hi - lo, 1.0)
    q = np.clip(np.round((np.where(finite, a, lo) - lo) / span * 65535.0), 0, 65535).astype(np.uint16)
    spec = encode(q, "u16")
    spec["lo"] = lo.tolist() if comp > 1 else float(lo[0])
    spec["hi"] = (lo + span).tolist() if comp > 1 else float(lo[0] + span[0])
    return spec


def dequantise(spec: dict, comp: int = 1) -> np.ndarray:
    """Inverse of :func:`quantise` / :func:`encode` (for tests and tools)."""
    np_dtype = {"u16": "<u2", "u32": "<u4", "i32": "<i4", "f32": "<f4"}[spec["dtype"]]
    raw = np.frombuffer(base64.b64decode(spec["data"]), dtype=np_dtype)
    if spec["dtype"] != "u16" or "lo" not in spec:
        return raw.astype(np.float64)
    lo = np.atleast_1d(np.asarray(spec["lo"], np.float64))
    hi = np.atleast_1d(np.asarray(spec["hi"], np.float64))
    q = raw.reshape(-1, comp).astype(np.float64)
    return (lo + q / 65535.0 * (hi - lo)).reshape(-1)


def check_budget(name: str, mb: float) -> float:
    """A size budget in MB: a finite number in [0, :data:`MAX_MESH_MB`] (one-line error naming ``name``)."""
    if isinstance(mb, bool) or not isinstance(mb, int | float) or not 0 <= mb <= MAX_MESH_MB:
        raise InputError(f"{name}: {mb}; allowed a number of MB in [0, {MAX_MESH_MB:g}]")
    return float(mb)


def _pick(n: int, k: int) -> np.ndarray:
    """``k`` evenly spread indices of ``range(n)`` (all of them if k >= n), first and last included."""
    if k >= n:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max(k, 1)).round().astype(np.int64))


# ------------------------------------------------------------------- payload
def particles_chunk(run: RunData, frames, *, quantised: bool = True) -> dict:
    """Positions, fields, times and time labels of ``frames`` (one array each, frames concatenated)."""
    frames = [int(f) for f in frames]
    n = len(run.spheroid)
    pos = np.empty((len(frames), n, 3))
    names = [f for f in run.field_names if f != "spheroid"]
    fields = {name: np.empty((len(frames), n)) for name in names}
    for i, f in enumerate(frames):
        pos[i] = run.positions(f)
        for name in names:
            fields[name][i] = run.field(name, f)
    enc = (lambda a, c: quantise(a, c)) if quantised else (lambda a, c: encode(a, "f32"))
    return {
        "frames": frames,
        "time": [float(run.time[f]) for f in frames],
        "labels": [run.time_label(f) for f in frames],
        "positions": enc(pos, 3),
        "fields": {name: enc(v, 1) for name, v in fields.items()},
    }


#: triangles per embedded surface at most: finer meshes are decimated (quadric edge collapse) before embedding,
#: so that the page shows surfaces of many frames within its budget; the page draws them a few hundred pixels
#: across, where a few thousand triangles look the same as tens of thousands
MAX_EMBEDDED_FACES = 4000


def mesh_payload(run: RunData, frames, budget_bytes: float) -> dict | None:
    """Meshes of evenly picked ``frames`` that have some, within ``budget_bytes`` of base64 text.

    Each surface holds at most :data:`MAX_EMBEDDED_FACES` triangles (decimated by
    :func:`spherofuse.surface.mesh.simplify`, which keeps it closed).
    """
    from scipy.spatial import cKDTree

    from ..surface.mesh import Mesh, simplify

    candidates = [int(f) for f in frames if int(f) in run.meshes]
    if not candidates or budget_bytes <= 0:
        return None

    def load(frame):
        ms = run.meshes[frame]
        paths = sorted(ms.spheroids.items()) if ms.spheroids else [(-1, ms.construct)]
        x = run.positions(frame)
        tree = cKDTree(x) if len(x) else None
        parts, size = [], 0
        for s, p in paths:
            v, f, _ = load_mesh(p)
            if len(f) == 0:
                continue
            if len(f) > MAX_EMBEDDED_FACES:
                small = simplify(Mesh(v, f), 1.0 - MAX_EMBEDDED_FACES / len(f))
                v, f = small.vertices, small.faces
            nearest = tree.query(v)[1] if tree is not None else np.zeros(len(v), np.int64)
            part = {
                "spheroid": int(s),
                "vertices": quantise(v, 3),
                "faces": encode(f, "u32"),
                "nearest": encode(nearest, "u32"),
                "n_vertices": len(v),
                "n_faces": len(f),
            }
            size += sum(len(part[k]["data"]) for k in ("vertices", "faces", "nearest"))
            parts.append(part)
        return {"frame": frame, "parts": parts}, size

    first, size0 = load(candidates[0])
    per = max(size0, 1)
    k = int(max(1, min(len(candidates), budget_bytes // per)))
    items, total = [], 0
    for i in _pick(len(candidates), k):
        item, size = (first, size0) if i == 0 else load(candidates[int(i)])
        if items and total + size > budget_bytes:
            break
        items.append(item)
        total += size
    return {
        "frames": [it["frame"] for it in items],
        "items": items,
        "available": len(candidates),
        "bytes": total,
    }


def read_tables(run_dir: Path, units: dict | None = None) -> list[dict]:
    """Plot specs of the run's CSV tables: x = ``time_h`` if present, else ``time``, else ``frame``."""
    import pandas as pd

    out = []
    for name in TABLE_FILES:
        path = Path(run_dir) / name
        if not path.exists():
            continue
        from ..io.files import input_file

        input_file(path, name)  # a FIFO or device in a run folder would block the page for ever
        try:
            df = pd.read_csv(path)
        except Exception as exc:  # pandas raises several types on a bad CSV
            raise InputError(f"{name}: {path} is not a readable CSV ({exc})") from None
        if df.empty:
            continue
        if "time_h" in df.columns:
            xcol, xlabel, hours = "time_h", "time (h)", True
        elif "time" in df.columns:
            xcol, xlabel, hours = "time", "time (simulation units)", False
        elif "frame" in df.columns:
            xcol, xlabel, hours = "frame", "frame", False
        else:
            xcol, xlabel, hours = None, "row", False
        group_col = None
        if "frame" in df.columns and df["frame"].duplicated().any():
            for c in df.columns:
                if _is_text(df[c]) and 1 < df[c].nunique() <= 12:
                    group_col = c
                    break
        for c in list(df.columns):  # fusion classes (paper: none, low, medium, complete) as ordinal codes
            if c != group_col and _is_text(df[c]):
                vals = set(df[c].dropna().astype(str).str.lower())
                if vals and vals <= set(FUSION_CLASSES):
                    codes = df[c].astype(str).str.lower().map({k: i for i, k in enumerate(FUSION_CLASSES)})
                    df[f"{c} (0 none, 1 low, 2 medium, 3 complete)"] = codes.astype(float)
        numeric = [
            c
            for c in df.columns
            if pd.api.types.is_numeric_dtype(df[c])
            and c not in ("frame", "time", "time_h")
            and c != group_col
        ]
        groups = [(None, df)] if group_col is None else list(df.groupby(group_col, sort=True))
        base = groups[0][1]
        step = max(1, math.ceil(len(base) / _MAX_PLOT_ROWS))
        base = base.iloc[::step]
        x = base[xcol].to_numpy(np.float64) if xcol else np.arange(len(base), dtype=np.float64)
        plots = []
        for title, cols in _group_columns(numeric):
            series = []
            for label, col in cols:
                for gname, g in groups:
                    gg = g.iloc[::step]
                    y = gg[col].to_numpy(np.float64)
                    if len(y) != len(x):  # groups of unequal length: align on x
                        gx = gg[xcol].to_numpy(np.float64) if xcol else np.arange(len(gg), dtype=np.float64)
                        y = (
                            np.interp(x, gx, y, left=np.nan, right=np.nan)
                            if len(gg) > 1
                            else np.full(len(x), np.nan)
                        )
                    nm = label if gname is None else (f"{gname}" if label == col else f"{label} {gname}")
                    series.append({"name": nm, "y": _jsonable(y)})
            plots.append({"title": title, "series": series})
        out.append(
            {
                "name": name,
                "rows": int(len(df)),
                "xlabel": xlabel,
                "xIsHours": hours,
                "x": _jsonable(x),
                "frame": base["frame"].astype(int).tolist()
                if "frame" in base.columns and group_col is None
                else None,
                "columns": [str(c) for c in df.columns],
                "plots": plots,
            }
        )
    return out


def _is_text(series) -> bool:
    import pandas as pd

    return series.dtype == object or pd.api.types.is_string_dtype(series)


def _group_columns(cols: list[str]) -> list[tuple[str, list[tuple[str, str]]]]:
    """Plots of a table: (title, [(series label, column)]).

    One plot gathers ``name_<i>_<j>[_unit]`` (pairs) and ``name_<i>[_unit]`` (spheroids, axes) columns sharing
    a name, and a measure with its ``silhouette_`` twin (3D against what a microscope sees).
    """
    import re

    pair = re.compile(r"^(?P<base>.+?)_(?P<i>\d+)_(?P<j>\d+)(?P<unit>_[a-z]+)?$")
    single = re.compile(r"^(?P<base>.+?)_(?P<i>\d+)(?P<unit>_[a-z]+)?$")
    present = set(cols)
    keyed: dict[str, list[tuple[str, str]]] = {}
    order: list[str] = []
    for c in cols:
        key, label = c, c
        if c.startswith("silhouette_") and c[len("silhouette_") :] in present:
            key, label = c[len("silhouette_") :], "silhouette"
        elif "silhouette_" + c in present:
            label = "3D"
        else:
            m = pair.match(c)
            if m:
                key, label = m["base"] + (m["unit"] or ""), f"{m['i']}-{m['j']}"
            else:
                m = single.match(c)
                if m:
                    key = m["base"] + (m["unit"] or "")
        if key not in keyed:
            keyed[key] = []
            order.append(key)
        keyed[key].append((label, c))
    out = []
    for key in order:
        cols_ = keyed[key]
        if len(cols_) == 1:  # a lone match is just a column name (e.g. max_abs_J_minus_1)
            out.append((cols_[0][1], [(cols_[0][1], cols_[0][1])]))
        else:
            out.append((key, cols_))
    return out


def _jsonable(a: np.ndarray) -> list:
    return [None if not math.isfinite(v) else float(v) for v in np.asarray(a, dtype=np.float64)]


def scenario_rows(text: str) -> list[tuple[str, str]]:
    """Flatten a scenario TOML into (dotted key, value) rows; unparsable text gives one row saying so."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        return [("(scenario)", f"not valid TOML: {exc}")]
    rows: list[tuple[str, str]] = []

    def walk(prefix, v):
        if isinstance(v, dict):
            for k, w in v.items():
                walk(f"{prefix}.{k}" if prefix else str(k), w)
        elif isinstance(v, list) and v and all(isinstance(w, dict) for w in v):
            for i, w in enumerate(v):
                walk(f"{prefix}[{i}]", w)
        else:
            rows.append((prefix, json.dumps(v) if not isinstance(v, str) else v))

    walk("", doc)
    return rows


def provenance(run: RunData) -> list[tuple[str, str]]:
    """Rows naming what made the run and the report."""
    import h5py

    from .. import __version__

    a = run.reader.attrs
    rows = [
        (k, str(a[k]))
        for k in ("spherofuse_version", "git_commit", "seed", "created", "format_version")
        if k in a
    ]
    rows.append(("units", json.dumps(run.units, sort_keys=True)))
    rows += [
        ("report written", _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")),
        ("report by", f"spherofuse {__version__}"),
        ("python", platform.python_version()),
        ("numpy", np.__version__),
        ("h5py", h5py.__version__),
        ("platform", platform.platform()),
    ]
    return rows


def spheroid_rows(run: RunData) -> list[list[str]]:
    sp = run.reader.spheroids
    factor, unit = run.length_unit()
    counts = np.bincount(run.spheroid, minlength=run.n_spheroids)
    rows = []
    for s in range(run.n_spheroids):
        r = float(sp["radius"][s]) if s < len(sp["radius"]) else float("nan")
        c = sp["centre"][s] if s < len(sp["centre"]) else [float("nan")] * 3
        rows.append(
            [
                str(s),
                sp["material"][s] if s < len(sp["material"]) else "",
                sp["model"][s] if s < len(sp["model"]) else "",
                f"{r:.4g}",
                f"{r * factor:.4g} {unit}" if run.physical else "",
                "(" + ", ".join(f"{v:.3g}" for v in c) + ")",
                str(int(counts[s])),
            ]
        )
    return rows


def build_payload(
    run: RunData,
    *,
    max_frames: int = 1000,
    max_mesh_mb: float = 2.0,
    field: str = "spheroid",
    cmap: str = "viridis",
    camera: str = "oblique",
    quantised: bool = True,
    max_particle_mb: float = 64.0,
) -> dict:
    """Everything the page's script needs (see ``assets/viewer.js``).

    At most ``max_frames`` frames (evenly picked), fewer if their particle data would pass
    ``max_particle_mb`` of base64 text (2 bytes per value, 4/3 for base64), so a large run still gives a page a
    browser opens.
    """
    check_choice("camera", camera, tuple(CAMERA_PRESETS))
    check_choice("cmap", cmap, COLORMAPS)
    field = run.check_field(field)
    if isinstance(max_frames, bool) or not isinstance(max_frames, int | np.integer) or max_frames < 1:
        raise InputError(f"max_frames: {max_frames} must be an integer >= 1")
    check_budget("max_mesh_mb", max_mesh_mb)
    per_frame = len(run.spheroid) * (3 + len(run.field_names) - 1) * (2 if quantised else 4) * 4 / 3
    fit = max(2, int(max_particle_mb * 1e6 // max(per_frame, 1.0)))
    idx = _pick(run.n_frames, min(max_frames, fit))
    factor, unit = run.length_unit()
    meshes = mesh_payload(run, idx, max_mesh_mb * 1e6)
    return {
        "title": run.run_dir.resolve().name,
        "particles": {
            "n": int(len(run.spheroid)),
            "spheroid": run.spheroid.astype(int).tolist(),
            "radius": run.particle_radius(),
            **particles_chunk(run, idx, quantised=quantised),
        },
        "n_frames_run": int(run.n_frames),
        "meshes": meshes,
        "spheroids": [{"index": s} for s in range(run.n_spheroids)],
        "spheroid_colours": (spheroid_colours(run.n_spheroids, *run.spheroid_geometry()) if run.n_spheroids > 2
                             else spheroid_colours(2)).round(4).tolist(),
        "colormaps": {c: colormap_table(c, 64).round(4).tolist() for c in COLORMAPS},
        "units": run.units,
        "length": {"factor": factor, "unit": unit},
        "tables": read_tables(run.run_dir, run.units),
        "start": {"field": field, "cmap": cmap, "camera": camera, "surfaces": bool(meshes)},
    }


# ---------------------------------------------------------------------- page
def _asset(name: str) -> str:
    try:
        return resources.files("spherofuse.viz").joinpath("assets", name).read_text(encoding="utf-8")
    except (FileNotFoundError, OSError):
        raise SpherofuseError(
            f"report: the page template spherofuse/viz/assets/{name} is missing from this installation "
            "(package data not installed); install spherofuse from its source folder with `pip install -e .`"
        ) from None


def _table(head: list[str], rows, num_cols=()) -> str:
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    body = "".join(
        "<tr>"
        + "".join(
            f"<td{' class=num' if i in num_cols else ''}>{html.escape(str(v))}</td>" for i, v in enumerate(r)
        )
        + "</tr>"
        for r in rows
    )
    return f'<table class="sf-table"><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>'


#: Characters written as JSON escapes inside a script element: no ``</script``, ``<!--`` or ``-->`` can form
#: (whatever a run folder or material is called), and U+2028/9 stay valid in any JavaScript context.
_SCRIPT_ESCAPES = {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028", "\u2029": "\\u2029"}


def script_safe_json(obj) -> str:
    """JSON text of ``obj`` safe to place inside an HTML ``<script>`` element (still valid JSON)."""
    text = json.dumps(obj, separators=(",", ":"), allow_nan=False)
    return "".join(_SCRIPT_ESCAPES.get(c, c) for c in text) if any(c in text for c in _SCRIPT_ESCAPES) else text


def json_script(payload: dict) -> str:
    """The payload as an inline JSON script element (``<``, ``>`` and ``&`` escaped: the text cannot close
    the element or open a comment, whatever the run folder is called)."""
    return f'<script type="application/json" id="sf-data">{script_safe_json(payload)}</script>'


def page(*, title: str, subtitle: str, sections: str, data_html: str, live_html: str = "") -> str:
    import re

    from .. import __version__

    js = _asset("viewer.js").replace("</script", "<\\/script")
    values = {
        "CSS": _asset("viewer.css"),
        "TITLE": html.escape(title),
        "SUBTITLE": subtitle,
        "VERSION": html.escape(__version__),
        "SECTIONS": sections,
        "LIVE": live_html,
        "DATA": data_html,
        "JS": js,
    }
    # one pass over the template only: a placeholder written inside user text (a scenario description, a
    # run.log line) is never expanded
    return re.sub(r"\{\{([A-Z]+)\}\}", lambda m: values.get(m.group(1), m.group(0)), _asset("page.html"))


def info_sections(run: RunData) -> str:
    """Scenario, spheroids and provenance sections (HTML)."""
    from ..io.files import read_text_input

    scen_path = run.run_dir / "scenario.toml"
    text = (
        read_text_input(scen_path, "scenario.toml", max_bytes=8 * 1024**2)
        if scen_path.exists()
        else str(run.reader.attrs.get("scenario_toml", ""))
    )
    rows = scenario_rows(text) if text.strip() else [("(scenario)", "no scenario.toml in the run folder")]
    log = run.run_dir / "run.log"
    log_html = ""
    if log.exists():
        with open(log, "rb") as fh:  # the first MB is plenty for the 80 lines shown
            lines = fh.read(1 << 20).decode("utf-8", errors="replace").splitlines()
        more = f"\n... ({len(lines) - 80} more lines)" if len(lines) > 80 else ""
        log_html = (
            f"<details><summary>run.log ({len(lines)} lines)</summary><pre>"
            f"{html.escape(chr(10).join(lines[:80]) + more)}</pre></details>"
        )
    sph = _table(
        ["#", "material", "model", "radius", "radius (physical)", "initial centre", "particles"],
        spheroid_rows(run),
        num_cols=(0, 3, 4, 6),
    )
    return (
        '<section id="sf-scenario"><h2>Scenario</h2><div class="sf-two"><div>'
        + _table(["key", "value"], rows)
        + "</div><div><h3>Spheroids</h3>"
        + sph
        + f"<details><summary>scenario.toml</summary><pre>{html.escape(text)}</pre></details>"
        + "</div></div></section>"
        + '<section id="sf-provenance"><h2>Provenance</h2>'
        + _table(["", ""], provenance(run))
        + log_html
        + "</section>"
    )


def subtitle(run: RunData) -> str:
    t0, t1 = run.time_label(0), run.time_label(run.n_frames - 1)
    return html.escape(
        f"{len(run.spheroid)} particles · {run.n_spheroids} spheroids · {run.n_frames} frames · "
        f"{t0} … {t1.replace('t = ', '')} · {run.run_dir.resolve()}"
    )


def write_report(
    run_dir,
    out=None,
    *,
    force: bool = False,
    max_frames: int = 1000,
    max_mesh_mb: float = 2.0,
    field: str = "spheroid",
    cmap: str = "viridis",
    camera: str = "oblique",
) -> Path:
    """Write the report page of ``run_dir`` (default ``RUN_DIR/report.html``) and return its path.

    Raises
    ------
    InputError
        Bad options, a run folder without frames, or an existing report without ``force``.
    """
    from ..io.files import atomic_path, replaceable_file, writable_folder

    run = RunData(run_dir)
    try:
        out = Path(out) if out is not None else Path(run_dir) / "report.html"
        replaceable_file(out, force, signature=REPORT_SIGNATURE)
        check_budget("max_mesh_mb", max_mesh_mb)
        payload = build_payload(
            run, max_frames=max_frames, max_mesh_mb=max_mesh_mb, field=field, cmap=cmap, camera=camera
        )
        text = page(
            title=f"spherofuse report: {payload['title']}",
            subtitle=subtitle(run),
            sections=info_sections(run),
            data_html=json_script(payload),
        )
        writable_folder(out.parent)
        with atomic_path(out) as tmp:
            tmp.write_text(text, encoding="utf-8")
        return out
    finally:
        run.close()
