"""Doublets built from real spheroid micrographs (``tests/analysis/data``), with their true outline.

The truth of a single spheroid is the convex hull of its nuclei (pixels of the maximum over the four channels
above Otsu's threshold, in the cluster that a 15-pixel closing joins to the body: stray cells outside are
left out): the body's envelope, found without the code under test.  A doublet is two crops side by side at a
centre distance ``overlap`` x the mean diameter, combined by maximum projection (fluorescence adds; the
maximum keeps the nuclei's texture), and its truth is the union of the two hulls, measured with
:func:`spherofuse.analysis.outline.measure_outline` (no blur: the exact cusp).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parent / "data"
#: µm per pixel of the shared images (their TIFF resolution tag: 0.8045 pixels per µm)
PIXEL_UM = 1.0 / 0.8045
LUMINANCE = np.array([0.2125, 0.7154, 0.0721])


def load(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The 4-channel stack (4, H, W) uint8 and the RGB composite (H, W, 3) uint8 of spheroid ``n`` (2 or 3)."""
    import imageio.v3 as iio
    import tifffile

    return tifffile.imread(DATA / f"fucci_spheroid_{n}_crop.tif"), iio.imread(DATA / f"fucci_spheroid_{n}_crop.png")


def hull_mask(stack: np.ndarray) -> np.ndarray:
    """The single body's true outline as a mask: convex hull of its nuclei (see the module)."""
    from scipy import ndimage as ndi
    from skimage import measure, morphology
    from skimage.filters import threshold_otsu

    mx = stack.max(axis=0).astype(float)
    nuclei = mx > threshold_otsu(mx)
    body = ndi.binary_closing(np.pad(nuclei, 20), structure=morphology.disk(15))[20:-20, 20:-20]
    labels = measure.label(body)
    areas = np.bincount(labels.ravel())
    areas[0] = 0
    return morphology.convex_hull_image(nuclei & (labels == int(areas.argmax())))


def truth(mask: np.ndarray):
    """Length, width, neck (pixels) of a mask's outline (:class:`OutlineMeasures`, exact: no blur correction)."""
    from skimage import measure

    from spherofuse.analysis.outline import measure_outline

    field = np.pad(mask.astype(float), 1)
    polys = [c[:, ::-1] - 1.0 for c in measure.find_contours(field, 0.5) if len(c) > 8]
    return measure_outline(polys, 1.0, edge_blur_px=None)


def _place(a: np.ndarray, offset: int, width: int) -> np.ndarray:
    out = np.zeros(a.shape[:-1] + (width,), a.dtype)
    out[..., offset:offset + a.shape[-1]] = a
    return out


def _common(x: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``x`` (..., H, W) padded with black to ``shape`` (centred)."""
    h, w = x.shape[-2:]
    top, left = (shape[0] - h) // 2, (shape[1] - w) // 2
    out = np.zeros(x.shape[:-2] + shape, x.dtype)
    out[..., top:top + h, left:left + w] = x
    return out


def doublet(n_a: int, n_b: int, overlap: float) -> dict:
    """Doublet of spheroids ``n_a`` (left) and ``n_b`` (right) at centre distance ``overlap`` x mean diameter.

    Returns ``stack`` (4, H, W) uint8, ``rgb`` (H, W, 3) uint8, ``mask`` (the true outline) and ``truth``.
    """
    (sa, ra), (sb, rb) = load(n_a), load(n_b)
    ma, mb = hull_mask(sa), hull_mask(sb)
    shape = (max(sa.shape[1], sb.shape[1]), max(sa.shape[2], sb.shape[2]))
    sa, sb = _common(sa, shape), _common(sb, shape)
    ra, rb = _common(np.moveaxis(ra, -1, 0), shape), _common(np.moveaxis(rb, -1, 0), shape)
    ma, mb = _common(ma, shape), _common(mb, shape)
    ca = np.nonzero(ma.any(axis=0))[0]
    cb = np.nonzero(mb.any(axis=0))[0]
    diameter = 0.5 * (2 * np.sqrt(ma.sum() / np.pi) + 2 * np.sqrt(mb.sum() / np.pi))
    # right copy shifted so that the hulls' column centres are overlap x diameter apart
    shift = int(round(0.5 * (ca.min() + ca.max()) + overlap * diameter - 0.5 * (cb.min() + cb.max())))
    width = shape[1] + shift
    stack = np.maximum(_place(sa, 0, width), _place(sb, shift, width))
    rgb = np.moveaxis(np.maximum(_place(ra, 0, width), _place(rb, shift, width)), 0, -1)
    mask = _place(ma, 0, width) | _place(mb, shift, width)
    return {"stack": stack, "rgb": rgb, "mask": mask, "truth": truth(mask)}


def single(n: int) -> dict:
    """Spheroid ``n`` alone: ``stack``, ``rgb``, ``mask``, ``truth``."""
    stack, rgb = load(n)
    mask = hull_mask(stack)
    return {"stack": stack, "rgb": rgb, "mask": mask, "truth": truth(mask)}


def write_stack(path: Path, stack: np.ndarray) -> Path:
    """Write a 4-channel stack as the shared images are (channels first, resolution tag in the default unit)."""
    import tifffile

    tifffile.imwrite(path, stack, resolution=(0.8045, 0.8045), resolutionunit=2, photometric="minisblack")
    return path
