"""Microscope images of spheroid doublets: reading, segmentation (scikit-image), measurement, overlays.

Silhouettes of simulated constructs are rendered to images (:func:`render_silhouette`) and measured by the
same :func:`measure_image`, so in-vitro and in-silico numbers share one code path.

Segmentation (bright field or fluorescence, 8/16-bit, grey or colour), at the scale of the body:

1. grey values in [0, 1] (``dtype`` range); polarity: objects darker than the background (bright field)
   are inverted, decided from the image border unless given;
2. the smoothing: Gaussian, from ``smooth`` pixels, doubled until the doublet holds most of the foreground
   (:func:`body_scale`: a speckle of nuclei is not yet a body) and while its outline is ragged
   (:func:`outline_roughness`); a textured body's smoothing is then kept within ``body_smooth`` of its size;
3. Otsu threshold, then a quadratic background surface ``B(x, y)`` fitted to the pixels away from the objects
   (uneven illumination), a second Otsu threshold on ``image - B``;
4. holes filled (a dark core), objects smaller than ``min_area`` removed; the largest object is the doublet
   (a second object at least ``pair_ratio`` as large and closer than its own diameter joins it: two
   spheroids not yet in contact; but when the largest has a neck of its own, :func:`measure_image` keeps it
   alone: a fused doublet, the second object a third body);
5. the object's own level ``F(x, y)`` (a plane fitted to a band just inside its edge: a dark core or dim
   centre is not the level the edge falls from) and the edge at half-way between background and object,
   ``(image - B) / (F - B) = 0.5``, traced with sub-pixel marching squares.  For a blurred step edge this is
   the true edge.

No doublet is reported (not measured) when no object is large enough, when its contrast is below
``min_contrast`` times the noise, or when it touches the image border (it would be cut).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from ..errors import InputError
from .micrograph import IMAGE_SUFFIXES, collect_images, read_micrograph  # noqa: F401  (re-exported)
from .outline import OutlineMeasures, measure_outline
from .profile import DEFAULT_THRESHOLDS


class NoDoublet(Exception):
    """The image holds no measurable doublet; the message says why."""


@dataclass
class SegmentOptions:
    """Segmentation settings (see the module docstring).

    Attributes
    ----------
    polarity : ``auto``, ``dark`` (objects darker than background: bright field) or ``bright`` (fluorescence)
    smooth : Gaussian sigma in pixels applied before thresholding and tracing (0: none)
    flatten : fit and remove a quadratic background (uneven illumination)
    min_area : smallest object in pixels (smaller ones are debris)
    min_contrast : object-minus-background level over the noise SD below which no doublet is reported
    pair_ratio : a second object this large relative to the first, and near, is the other spheroid
    neck_tolerance : relative waist depth below which the outline has no neck (complete fusion)
    deblur_neck : restore a cusped neck rounded by blur (see :func:`.outline._deblur_neck`)
    auto_scale : search the body's scale (step 2 of the module); False: smooth by exactly ``smooth``
    body_share : share of the foreground the doublet must hold for the smoothing to show a body
    max_roughness : largest relative excess length of the outline over itself smoothed (a ragged outline)
    body_smooth : (least, largest) smoothing of a textured body, as fractions of its equivalent diameter
    """

    polarity: str = "auto"
    smooth: float = 1.0
    flatten: bool = True
    min_area: int = 200
    min_contrast: float = 4.0
    pair_ratio: float = 0.2
    neck_tolerance: float = 0.01
    deblur_neck: bool = True
    auto_scale: bool = True
    body_share: float = 0.95
    max_roughness: float = 0.015
    body_smooth: tuple = (0.025, 0.035)


#: Settings for noise-free silhouettes rendered from simulations: no smoothing (nothing to denoise), no background
#: surface (the background is exactly 0: a fitted one is 0 too, at the cost of a fit per image).
SILHOUETTE_OPTIONS = SegmentOptions(polarity="bright", smooth=0.0, flatten=False, min_area=20, min_contrast=0.0,
                                    auto_scale=False)


@dataclass
class ImageResult:
    """The measures of one image plus what is needed to draw the overlay."""

    measures: OutlineMeasures
    contours: list            # list of (M, 2) arrays (row, col)
    pixel_size: float
    image: np.ndarray         # grey image in [0, 1] as read (before inversion)
    diagnostics: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------------------------- reading
def read_image(path: str | os.PathLike, channel: int | str | None = None, project: str | None = None,
               plane: int | None = None, pages: str = "channels") -> np.ndarray:
    """Read one grey image in [0, 1] from a file (see :mod:`.micrograph` for channels, planes, stacks).

    Raises
    ------
    InputError
        If the file cannot be read, or holds several frames (use :func:`.micrograph.read_micrograph`).
    """
    mg = read_micrograph(path, channel=channel, project=project, plane=plane, pages=pages)
    if len(mg.frames) != 1:
        raise InputError(f"image: {Path(path).name} holds {len(mg.frames)} frames; read it with read_micrograph")
    return mg.frames[0]


# ------------------------------------------------------------------------------------------ segmentation
def _poly_design(rr: np.ndarray, cc: np.ndarray, shape, degree: int) -> np.ndarray:
    y = rr / max(shape[0] - 1, 1) * 2 - 1
    x = cc / max(shape[1] - 1, 1) * 2 - 1
    cols = [np.ones_like(x)]
    if degree >= 1:
        cols += [x, y]
    if degree >= 2:
        cols += [x * x, x * y, y * y]
    return np.column_stack(cols)


def _fit_surface(values: np.ndarray, mask: np.ndarray, degree: int, max_samples: int = 20000) -> np.ndarray:
    """Least-squares polynomial surface of ``values`` over ``mask`` pixels, evaluated on the whole image."""
    rr, cc = np.nonzero(mask)
    if len(rr) < 10:
        return np.full(values.shape, float(np.median(values)))
    if len(rr) > max_samples:
        pick = np.random.default_rng(0).choice(len(rr), max_samples, replace=False)
        rr, cc = rr[pick], cc[pick]
    A = _poly_design(rr.astype(float), cc.astype(float), values.shape, degree)
    z = values[rr, cc]
    coef = _least_squares(A, z)
    resid = z - A @ coef          # one robust pass: drop outliers (debris) and refit
    keep = np.abs(resid) <= 3.0 * (1.4826 * np.median(np.abs(resid - np.median(resid))) + 1e-12)
    if keep.sum() > A.shape[1] * 3:
        coef = _least_squares(A[keep], z[keep])
    # evaluate by broadcasting (no full-image design matrix: large images stay cheap)
    h, w = values.shape
    y = (np.arange(h, dtype=float) / max(h - 1, 1) * 2 - 1)[:, None]
    x = (np.arange(w, dtype=float) / max(w - 1, 1) * 2 - 1)[None, :]
    terms = [np.ones((1, 1))]
    if degree >= 1:
        terms += [x, y]
    if degree >= 2:
        terms += [x * x, x * y, y * y]
    out = np.zeros((h, w))
    for c, t in zip(coef, terms, strict=True):
        out = out + c * t
    return out


def _least_squares(A: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Least-squares coefficients of ``A @ c ~ z`` for a tall, well-conditioned design (a few columns).

    The normal equations are ~10x cheaper than an SVD for 20,000 x 6 and agree with it to rounding while
    the design is well conditioned (polynomials of coordinates scaled to [-1, 1]); otherwise the SVD
    (``numpy.linalg.lstsq``) decides.
    """
    AtA = A.T @ A
    if np.linalg.cond(AtA) < 1e8:
        return np.linalg.solve(AtA, A.T @ z)
    return np.linalg.lstsq(A, z, rcond=None)[0]


def _dilate_cross(mask: np.ndarray, k: int) -> np.ndarray:
    """``scipy.ndimage.binary_dilation(mask, iterations=k)`` (4-neighbour cross): pixels within taxicab
    distance ``k`` of the mask, from one distance transform instead of ``k`` passes (the same pixels)."""
    from scipy import ndimage as ndi

    if not mask.any():
        return np.zeros(mask.shape, bool)
    return ndi.distance_transform_cdt(~mask, metric="taxicab") <= k


def _erode_cross(mask: np.ndarray, k: int) -> np.ndarray:
    """``scipy.ndimage.binary_erosion(mask, iterations=k)`` (cross, outside the image counts as empty): pixels
    farther than taxicab distance ``k`` from every unmasked pixel (the same pixels, one pass)."""
    from scipy import ndimage as ndi

    if not mask.any():
        return np.zeros(mask.shape, bool)
    return ndi.distance_transform_cdt(np.pad(mask, 1), metric="taxicab")[1:-1, 1:-1] > k


@njit(cache=True, nogil=True)
def _uniform_histogram(a, first, last, edges):
    """Counts of ``a`` in the bins ``edges`` (uniform from ``first`` to ``last``), binned exactly as
    ``np.histogram(a, len(edges) - 1, (first, last))`` bins them: the scaled index, then its one-ulp corrections
    against the edges (the last bin holds its right edge)."""
    nbins = edges.shape[0] - 1
    counts = np.zeros(nbins, np.int64)
    denom = last - first
    for x in a:
        if not (x >= first and x <= last):
            continue
        k = int((x - first) / denom * nbins)
        if k == nbins:
            k -= 1
        if x < edges[k]:
            k -= 1
        if x >= edges[k + 1] and k != nbins - 1:
            k += 1
        counts[k] += 1
    return counts


@njit(cache=True, nogil=True)
def _finite_range(a):
    """Smallest and largest finite value of ``a`` (1D) and how many values are finite."""
    lo = np.inf
    hi = -np.inf
    count = 0
    for x in a:
        if math.isfinite(x):
            count += 1
            lo = min(lo, x)
            hi = max(hi, x)
    return lo, hi, count


def _otsu(values: np.ndarray) -> float:
    """Otsu's threshold of the finite values (scikit-image's ``threshold_otsu``, 256 bins over their range).

    The histogram is counted in one compiled pass, bin for bin the one scikit-image takes from ``np.histogram``
    (the same threshold; ``np.histogram`` took most of the time of measuring a small silhouette)."""
    from skimage.filters import threshold_otsu
    if values.dtype != np.float64:
        v = values[np.isfinite(values)]
        if v.size == 0 or np.ptp(v) == 0:
            raise NoDoublet("no doublet found: the image is uniform")
        return float(threshold_otsu(v))
    v = np.ascontiguousarray(values).ravel()
    first, last, finite = _finite_range(v)
    if finite < v.size:
        v = v[np.isfinite(v)]
    if finite == 0 or first == last:
        raise NoDoublet("no doublet found: the image is uniform")
    edges = np.linspace(first, last, 257)
    counts = _uniform_histogram(v, first, last, edges)
    return float(threshold_otsu(hist=(counts, (edges[:-1] + edges[1:]) / 2.0)))


def _foreground(gs: np.ndarray, polarity: str) -> tuple[np.ndarray, float]:
    """Otsu mask of the (polarity-corrected) smoothed image, holes filled, and the signed threshold."""
    from scipy import ndimage as ndi

    thr = _otsu(gs)
    mask = gs > thr if polarity == "bright" else gs < thr
    return ndi.binary_fill_holes(mask), thr


def _chosen_objects(labels: np.ndarray, areas: np.ndarray, opts: SegmentOptions) -> list[int]:
    """The largest object, and a second one at least ``pair_ratio`` as large and nearer than its diameter."""
    from scipy import ndimage as ndi

    order = np.argsort(areas)[::-1]
    first = int(order[0])
    chosen = [first]
    if len(order) > 1 and areas[order[1]] >= max(opts.pair_ratio * areas[first], opts.min_area):
        second = int(order[1])
        sl = ndi.find_objects((labels == first) | (labels == second), max_label=1)[0]
        dist = ndi.distance_transform_edt(labels[sl] != first)
        gap = float(dist[labels[sl] == second].min())
        if gap < 2.0 * np.sqrt(areas[second] / np.pi):
            chosen.append(second)
    return chosen


def _body_share(g: np.ndarray, sigma: float, polarity: str, opts: SegmentOptions) -> float:
    """Share of the foreground (at smoothing ``sigma``) held by the doublet's object(s)."""
    from skimage import measure
    from skimage.filters import gaussian

    gs = gaussian(g, sigma, preserve_range=True) if sigma > 0 else g
    mask, _ = _foreground(gs, polarity)
    labels = measure.label(mask, connectivity=2)
    if labels.max() == 0:
        return 0.0
    areas = np.bincount(labels.ravel())
    areas[0] = 0
    return float(areas[_chosen_objects(labels, areas, opts)].sum() / areas.sum())


def body_scale(g: np.ndarray, opts: SegmentOptions, polarity: str) -> float:
    """Smoothing (Gaussian sigma, pixels) at which the body, not its texture, is the foreground.

    A real spheroid is a speckle of separate nuclei (often with a dark core): at a small smoothing its Otsu
    foreground is hundreds of specks and the largest holds a few percent of it.  The smoothing is doubled
    from ``smooth`` until the doublet's object(s) hold at least ``body_share`` of the foreground (holes
    filled), and then doubled ``extra_octaves`` more times so that gaps between rim nuclei do not notch the
    outline.  A smooth body (bright field, a stained disc) passes at the first step and keeps ``smooth``.
    """
    sigma = opts.smooth
    limit = max(min(g.shape) / 16.0, opts.smooth)
    while True:
        if _body_share(g, sigma, polarity, opts) >= opts.body_share:
            return sigma
        if sigma >= limit:
            raise NoDoublet(f"no doublet found: no body stands out at any smoothing up to {limit:.3g} px")
        sigma = min(max(2.0 * sigma, 1.0), limit)


def outline_roughness(contours: list[np.ndarray]) -> float:
    """Relative excess length of the outline over the outline smoothed along its arc length.

    The smoothing (Gaussian along the arc, SD 2 % of the object's size, at least 3 pixels) keeps the shape of
    a body (lobes, neck) and removes ragged detail at the scale of nuclei: an outline traced through the
    texture of a speckled body is 10-40 % longer than its smoothed self; a body's outline is within 1 %.
    """
    from scipy.ndimage import gaussian_filter1d

    size = np.sqrt(sum(_polygon_area(c) for c in contours))
    ell = max(3.0, 0.02 * size)
    total = smooth = 0.0
    for c in contours:
        seg = np.hypot(*np.diff(np.vstack([c, c[:1]]), axis=0).T)
        length = float(seg.sum())
        if length < 8 * ell:
            continue
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        n = int(np.ceil(length))
        at = np.arange(n) * (length / n)
        closed = np.vstack([c, c[:1]])
        pts = np.column_stack([np.interp(at, arc, closed[:, 0]), np.interp(at, arc, closed[:, 1])])
        sm = gaussian_filter1d(pts, ell * n / length, axis=0, mode="wrap")
        total += length
        smooth += float(np.hypot(*np.diff(np.vstack([sm, sm[:1]]), axis=0).T).sum())
    return total / smooth - 1.0 if smooth > 0 else 0.0


def segment(img: np.ndarray, opts: SegmentOptions) -> tuple[list[np.ndarray], dict]:
    """Trace the doublet's outline(s) in a grey image; returns contours (row, col) and diagnostics.

    With ``opts.auto_scale`` the smoothing starts at the body scale (:func:`body_scale`) and is doubled while
    the traced outline is rougher than ``opts.max_roughness`` (:func:`outline_roughness`): ragged at the
    scale of nuclei, not yet the body's outline.

    Raises
    ------
    NoDoublet
        With the reason, when no doublet can be measured.
    """
    from skimage.filters import gaussian

    g = img.astype(np.float64)
    g1 = gaussian(g, opts.smooth, preserve_range=True) if opts.smooth > 0 else g.copy()
    thr = _otsu(g1)
    polarity = opts.polarity
    if polarity == "auto":
        border = np.concatenate([g1[0], g1[-1], g1[:, 0], g1[:, -1]])
        polarity = "dark" if np.median(border) > thr else "bright"
    if not opts.auto_scale:
        return _trace(g, g1, opts.smooth, polarity, opts)
    sigma = body_scale(g, opts, polarity)
    limit = max(min(g.shape) / 16.0, opts.smooth)
    while True:
        gs = g1 if sigma == opts.smooth else gaussian(g, sigma, preserve_range=True)
        out, diag = _trace(g, gs, sigma, polarity, opts)
        diag["roughness"] = outline_roughness(out)
        if diag["roughness"] <= opts.max_roughness or sigma >= limit:
            break
        sigma = min(max(2.0 * sigma, 1.0), limit)
    if sigma == opts.smooth:
        return out, diag
    # a textured body: keep the smoothing within body_smooth of the body's size (equivalent diameter of the
    # traced object): enough to bridge the gaps between nuclei everywhere, not so much that it fills the neck
    size = 2.0 * np.sqrt(float(diag["mask"].sum()) / np.pi)
    lo, hi = opts.body_smooth[0] * size, opts.body_smooth[1] * size
    final = float(np.clip(sigma, max(lo, opts.smooth), max(hi, opts.smooth)))
    if final == sigma:
        return out, diag
    out, diag2 = _trace(g, gaussian(g, final, preserve_range=True), final, polarity, opts)
    diag2["roughness"] = outline_roughness(out)
    return out, diag2


def _trace(g: np.ndarray, gs: np.ndarray, sigma: float, polarity: str, opts: SegmentOptions
           ) -> tuple[list[np.ndarray], dict]:
    """Outline of the doublet in ``g`` smoothed to ``gs`` (Gaussian ``sigma``): steps 3-5 of the module."""
    from scipy import ndimage as ndi
    from skimage import measure, morphology

    if polarity == "dark":
        gs, g = -gs, -g
    mask = gs > _otsu(gs)
    if opts.flatten:
        away = ~_dilate_cross(mask, max(5, int(round(2 * sigma))))
        if away.sum() > 0.05 * away.size:
            B = _fit_surface(gs, away, degree=2)
        else:
            B = np.full(gs.shape, float(np.median(gs[~mask])) if (~mask).any() else 0.0)
    else:
        B = np.full(gs.shape, float(np.median(gs[~mask])) if (~mask).any() else 0.0)
    d = gs - B
    mask = d > _otsu(d)
    mask = ndi.binary_fill_holes(mask)
    labels = measure.label(mask, connectivity=2)
    if labels.max() == 0:
        raise NoDoublet("no doublet found: nothing stands out from the background")
    areas = np.bincount(labels.ravel())
    areas[0] = 0
    first = int(np.argmax(areas))
    if areas[first] < opts.min_area:
        raise NoDoublet(f"no doublet found: the largest object has {int(areas[first])} pixels "
                        f"(< min area {opts.min_area})")
    chosen = _chosen_objects(labels, areas, opts)
    obj = np.isin(labels, chosen)
    # the object's own level from a band just inside its edge: a dark (necrotic) core or a dim centre is
    # not the level the edge falls from
    band_in = max(3, int(round(1.5 * sigma)))
    band_width = max(6, int(round(3 * sigma)))
    outer = ndi.binary_erosion(obj, structure=morphology.disk(band_in))
    inner = outer & ~_erode_cross(outer, band_width)
    if inner.sum() < 10:
        inner = obj
    F = _fit_surface(d, inner, degree=1)
    noise = _noise_sd(g, np.ones(g.shape, bool))     # robust: edges are a small share of the pixels
    contrast = float(np.median(F[obj]))
    if opts.min_contrast > 0 and noise > 0 and contrast < opts.min_contrast * noise:
        raise NoDoublet(f"no doublet found: contrast {contrast:.3g} is below {opts.min_contrast} x noise "
                        f"{noise:.3g}")
    if obj[0].any() or obj[-1].any() or obj[:, 0].any() or obj[:, -1].any():
        raise NoDoublet("no doublet found: the object touches the image border (it would be cut)")
    if not np.all(F[obj] > 0):
        F = np.maximum(F, 0.5 * contrast)
    norm = d / np.where(F > 1e-12, F, 1e-12)
    region = _dilate_cross(obj, max(4, int(round(2 * sigma))))
    field = np.where(region, norm, 0.0)
    field = np.pad(field, 1, constant_values=0.0)
    contours = [c - 1.0 for c in measure.find_contours(field, 0.5)]
    contours = [c for c in contours if len(c) >= 8 and np.allclose(c[0], c[-1])]
    if not contours:
        raise NoDoublet("no doublet found: no closed outline")
    # keep the outer boundaries of each chosen object (positive signed area in x = column, y = row; holes
    # are negative); an object may split into parts at the half level (a neck thinner than the blur)
    out, owner = [], []      # owner: which chosen object (0: the largest) each outline belongs to
    for k, lab in enumerate(chosen):
        mine = [c for c in contours if _contour_label(c, labels) == lab and _signed_area(c) > 0]
        if mine:
            biggest = max(_signed_area(c) for c in mine)
            kept = [c for c in mine if _signed_area(c) >= 0.01 * biggest]
            # an island inside a hole (a bright patch within a dark core) is traced as a positive outline
            # too, but it is inside the body, not a part of its boundary: it would add its own area to the
            # outline's moments and, shrunk by the arc-length smoothing of the body's scale, read as a
            # ragged outline (outline_roughness) and double the smoothing
            kept = [c for c in kept if not any(_inside(c, o) for o in kept if o is not c)]
            out.extend(kept)
            owner.extend([k] * len(kept))
    if not out:
        out, owner = [max(contours, key=_polygon_area)], [0]
    # edge blur: for an erf edge of unit step and SD sigma the steepest slope is 1 / (sigma sqrt(2 pi))
    from scipy.ndimage import map_coordinates
    gy, gx = np.gradient(norm)
    pts = np.concatenate(out).T
    grad = np.hypot(map_coordinates(gy, pts, order=1), map_coordinates(gx, pts, order=1))
    gmed = float(np.median(grad)) if grad.size else 0.0
    blur = 1.0 / (np.sqrt(2 * np.pi) * gmed) if gmed > 0 else 0.0
    return out, {"polarity": polarity, "noise_sd": noise, "contrast": contrast, "n_objects": len(chosen),
                 "outline_owner": owner,
                 "edge_blur_px": blur, "smooth_px": sigma, "mask": obj, "background": B}


def _object_mask(contours: list[np.ndarray], mask: np.ndarray) -> np.ndarray:
    """Pixels of ``mask`` inside any of the (row, col) ``contours``."""
    from skimage.draw import polygon

    inside = np.zeros(mask.shape, bool)
    for c in contours:
        rr, cc = polygon(c[:, 0], c[:, 1], shape=mask.shape)
        inside[rr, cc] = True
    return inside


def _noise_sd(g: np.ndarray, region: np.ndarray) -> float:
    """Noise SD from pixel differences (robust to slow illumination gradients) in ``region``."""
    dx = np.diff(g, axis=1)[region[:, 1:] & region[:, :-1]]
    if dx.size < 20:
        return 0.0
    return float(1.4826 * np.median(np.abs(dx - np.median(dx))) / np.sqrt(2.0))


def _signed_area(c: np.ndarray) -> float:
    """Signed area of a (row, col) contour in x = column, y = row: positive around objects, negative holes."""
    y, x = c[:, 0], c[:, 1]
    return float((np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)


def _inside(c: np.ndarray, other: np.ndarray) -> bool:
    """Whether the closed (row, col) contour ``c`` lies inside ``other`` (contours of one level never cross,
    so one vertex decides; ``other`` must be the larger)."""
    from skimage.measure import points_in_poly

    return _polygon_area(other) > _polygon_area(c) and bool(points_in_poly(c[:1], other)[0])


def _polygon_area(c: np.ndarray) -> float:
    return abs(_signed_area(c))


def _contour_label(c: np.ndarray, labels: np.ndarray) -> int:
    r = np.clip(np.round(c[:, 0]).astype(int), 0, labels.shape[0] - 1)
    q = np.clip(np.round(c[:, 1]).astype(int), 0, labels.shape[1] - 1)
    vals = labels[r, q]
    vals = vals[vals > 0]
    return int(np.bincount(vals).argmax()) if vals.size else 0


def measure_image(img: np.ndarray, pixel_size: float = 1.0, opts: SegmentOptions | None = None,
                  thresholds=DEFAULT_THRESHOLDS) -> ImageResult:
    """Segment and measure a doublet in a grey image (values in [0, 1]).

    Raises
    ------
    NoDoublet
        When no doublet can be measured.
    """
    opts = opts or SegmentOptions()
    contours, diag = segment(img, opts)

    def outline_measures(cs):
        return measure_outline([c[:, ::-1].copy() for c in cs], pixel_size, thresholds=thresholds,
                               neck_tolerance=opts.neck_tolerance,
                               edge_blur_px=diag["edge_blur_px"] if opts.deblur_neck else None)

    owner = diag.get("outline_owner", [0] * len(contours))
    if diag.get("n_objects", 1) > 1:
        # a second object joined the largest as the other spheroid of a doublet not yet in contact; but when
        # the largest has a neck of its own it is already a fused doublet, and the second is a third body:
        # measured together the pair's waist is the gap between them (contact 0), not the doublet's neck.
        # A shallow "neck" (the complete class: contact > 0.87 of the width) is not told apart from the bumps
        # of one round body's outline (a sampled sphere's silhouette), so it does not make a doublet of it
        own = [c for c, k in zip(contours, owner, strict=True) if k == 0]
        alone = outline_measures(own) if own else None
        if alone is not None and alone.has_waist and alone.fusion_class != "complete":
            diag.update(n_objects=1, other_bodies=1, outline_owner=[0] * len(own),
                        mask=diag["mask"] & _object_mask(own, diag["mask"]))
            return ImageResult(measures=alone, contours=own, pixel_size=pixel_size, image=img,
                               diagnostics=diag)
    m = outline_measures(contours)
    return ImageResult(measures=m, contours=contours, pixel_size=pixel_size, image=img, diagnostics=diag)


# ------------------------------------------------------------------------------------------- silhouettes
def render_silhouette(points_2d: np.ndarray, radius: float, pixel: float, margin_px: int = 6
                      ) -> np.ndarray:
    """Render the union of discs (projected particle balls) as an anti-aliased coverage image.

    Coverage is ``clip(0.5 - d / pixel, 0, 1)`` with ``d`` the signed distance to the union of discs
    (distance to the nearest centre minus ``radius``), so the 0.5 level is the exact outline.  Rows follow
    the second coordinate, columns the first.  Each disc is rasterised over the pixels within
    ``radius + pixel`` of its centre (farther ones have zero coverage), keeping the nearest centre per pixel.
    """
    points_2d = np.ascontiguousarray(points_2d, dtype=np.float64)
    lo = points_2d.min(axis=0) - radius - margin_px * pixel
    hi = points_2d.max(axis=0) + radius + margin_px * pixel
    nx = int(np.ceil((hi[0] - lo[0]) / pixel)) + 1
    ny = int(np.ceil((hi[1] - lo[1]) / pixel)) + 1
    if nx * ny > 40_000_000:
        raise InputError(f"silhouette: {nx}x{ny} pixels is too many; choose a coarser silhouette pixel")
    xs = lo[0] + pixel * np.arange(nx)
    ys = lo[1] + pixel * np.arange(ny)
    d2 = np.full((ny, nx), np.inf)
    _nearest_centre_sq(points_2d, xs, ys, float(radius + pixel), d2)
    dist = np.sqrt(d2)
    d = dist - radius
    cov = np.clip(0.5 - d / pixel, 0.0, 1.0)
    cov[~np.isfinite(dist)] = 0.0
    return cov


@njit(cache=True, nogil=True)
def _nearest_centre_sq(points, xs, ys, reach, d2):
    """Squared distance from each pixel (ys[i], xs[j]) to its nearest point within ``reach``, into ``d2``."""
    nx, ny = xs.shape[0], ys.shape[0]
    x0, y0 = xs[0], ys[0]
    step_x = xs[1] - x0 if nx > 1 else 1.0
    step_y = ys[1] - y0 if ny > 1 else 1.0
    r2 = reach * reach
    for k in range(points.shape[0]):
        px, py = points[k, 0], points[k, 1]
        # index ranges with a pixel to spare (the grid is lo + pixel * i, rounding aside); the test decides
        j0 = max(0, int(np.floor((px - reach - x0) / step_x)) - 1)
        j1 = min(nx - 1, int(np.ceil((px + reach - x0) / step_x)) + 1)
        i0 = max(0, int(np.floor((py - reach - y0) / step_y)) - 1)
        i1 = min(ny - 1, int(np.ceil((py + reach - y0) / step_y)) + 1)
        for i in range(i0, i1 + 1):
            dy = ys[i] - py
            for j in range(j0, j1 + 1):
                dx = xs[j] - px
                q = dx * dx + dy * dy
                if q <= r2 and q < d2[i, j]:
                    d2[i, j] = q


# ---------------------------------------------------------------------------------------------- overlay
def draw_overlay(result: ImageResult, path: str | os.PathLike, title: str = "", unit: str = "µm") -> None:
    """Save a PNG showing the image, the traced outline and the measured length, width and neck."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = result.image
    m = result.measures
    geo = m.geometry
    h, w = img.shape
    scale = 8.0 / max(h, w)
    fig = plt.figure(figsize=(max(w * scale, 3.0), max(h * scale, 3.0) + 0.6), dpi=max(100, int(max(h, w) / 8)))
    ax = fig.add_axes([0, 0, 1, 0.92])
    ax.imshow(img, cmap="gray", interpolation="nearest")
    for c in result.contours:
        ax.plot(c[:, 1], c[:, 0], color="#00e5ff", lw=1.2)
    c0, u, v = geo["centroid"], geo["axis"], geo["normal"]
    prof = geo["profile"]

    def seg(s, t0, t1, color, label):
        p0 = c0 + s * u + t0 * v
        p1 = c0 + s * u + t1 * v
        ax.plot([p0[0], p1[0]], [p0[1], p1[1]], color=color, lw=1.8, label=label)

    s_lo, s_hi = geo["s_range"]
    p0, p1 = c0 + s_lo * u, c0 + s_hi * u
    ps = result.pixel_size
    ax.plot([p0[0], p1[0]], [p0[1], p1[1]], color="#ffb000", lw=1.8, label=f"length {m.length:.4g} {unit}")
    t_lo, t_hi = geo["t_range"]
    seg(geo["width_s"], t_lo, t_hi, "#ff3df5", f"width {m.width:.4g} {unit}")
    tmin, tmax = prof.bounds(np.array([geo["neck_s"]]))
    if m.has_waist and np.isfinite(tmin[0]):     # drawn with the measured (blur-corrected) length, centred
        mid, half = 0.5 * (tmin[0] + tmax[0]), 0.5 * m.contact / ps
        seg(geo["neck_s"], mid - half, mid + half, "#39ff14", f"neck {m.contact:.4g} {unit}")
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.axis("off")
    ax.legend(loc="lower right", fontsize=8, framealpha=0.7)
    what = (f"sin²θ={m.sin2_theta:.3f} ({m.fusion_class})" if m.has_waist
            else "one body (no neck): a single spheroid, not a fused doublet")
    fig.text(0.01, 0.95, (title + "  " if title else "") + f"{what}, pixel {ps:g} {unit}", fontsize=8)
    fig.savefig(path, format="png")
    plt.close(fig)
