"""The silhouette and segmentation fast paths equal the plain algorithms they replace."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage as ndi
from scipy.spatial import cKDTree

from spherofuse.analysis.image import _dilate_cross, _erode_cross, _least_squares, render_silhouette


@pytest.mark.parametrize("n, radius, pixel", [(1, 0.5, 0.1), (3, 1.0, 0.05), (300, 0.08, 0.01)])
def test_silhouette_equals_nearest_centre_coverage(n, radius, pixel):
    pts = np.random.default_rng(n).normal(size=(n, 2))
    got = render_silhouette(pts, radius, pixel)
    lo = pts.min(axis=0) - radius - 6 * pixel
    ny, nx = got.shape
    X, Y = np.meshgrid(lo[0] + pixel * np.arange(nx), lo[1] + pixel * np.arange(ny))
    dist, _ = cKDTree(pts).query(np.column_stack([X.ravel(), Y.ravel()]), distance_upper_bound=radius + pixel)
    want = np.clip(0.5 - (dist - radius) / pixel, 0.0, 1.0)
    want[~np.isfinite(dist)] = 0.0
    assert np.abs(got - want.reshape(ny, nx)).max() < 1e-12


def test_cross_dilation_and_erosion_equal_iterated_scipy():
    rng = np.random.default_rng(0)
    for trial in range(60):
        h, w = rng.integers(1, 40, 2)
        m = ndi.gaussian_filter(rng.random((h, w)), rng.uniform(0.5, 3)) > rng.uniform(0.3, 0.7)
        if trial % 10 == 0:
            m[:] = trial % 20 == 0  # all set / all clear
        for k in (1, 4):
            assert (_dilate_cross(m, k) == ndi.binary_dilation(m, iterations=k)).all()
            assert (_erode_cross(m, k) == ndi.binary_erosion(m, iterations=k)).all()


def test_least_squares_agrees_with_svd_and_falls_back_when_singular():
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-1, 1, (2, 500))
    A = np.column_stack([np.ones_like(x), x, y, x * x, x * y, y * y])
    z = A @ np.array([1.0, -2.0, 0.5, 3.0, 0.1, -1.0]) + 0.01 * rng.normal(size=500)
    assert np.allclose(_least_squares(A, z), np.linalg.lstsq(A, z, rcond=None)[0], rtol=0, atol=1e-10)
    flat = A.copy()
    flat[:, 2] = flat[:, 1]  # two equal columns: the SVD's minimum-norm answer
    assert np.allclose(_least_squares(flat, z), np.linalg.lstsq(flat, z, rcond=None)[0])


def test_otsu_equals_scikit_image():
    """The compiled histogram gives scikit-image's threshold bit for bit: values on bin edges, ties, NaN/inf (left
    out), 2D input; a uniform image is no doublet."""
    from skimage.filters import threshold_otsu

    from spherofuse.analysis.image import NoDoublet, _otsu

    rng = np.random.default_rng(7)
    for k in range(400):
        n = int(rng.integers(2, 3000))
        a = [rng.random(n), np.round(rng.random(n) * rng.integers(2, 300)) / 7.0,  # many values on bin edges
             np.concatenate([rng.normal(0, 1, n), rng.normal(5, 0.3, n // 3 + 1)]),
             rng.integers(0, 256, n) / 255.0][k % 4]
        if k % 3 == 0:
            a = a.copy()
            a[rng.random(a.size) < 0.1] = np.nan
            a[rng.random(a.size) < 0.05] = -np.inf
        finite = a[np.isfinite(a)]
        if finite.size == 0 or np.ptp(finite) == 0:
            continue
        assert _otsu(a.reshape(1, -1) if k % 2 else a) == float(threshold_otsu(finite))
    for uniform in (np.ones((4, 4)), np.full(5, np.nan), np.array([2.0, np.inf, 2.0])):
        with pytest.raises(NoDoublet, match="uniform"):
            _otsu(uniform)
