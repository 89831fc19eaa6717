"""Utility of eqs. 3.13-3.17: entropy, disk information gain, normalisation, argmax ties."""

import numpy as np
import pytest

from explorer.planning.utility import (
    argmax_random_tie,
    cell_entropy,
    gain_radius,
    information_gain,
    minmax_normalise,
    utility,
)
from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import Plate
from ugw_slam.mapping.grid import GridSpec, regrid


def test_entropy_limits():
    e = cell_entropy([0.0, 0.5, 1.0, 0.2])
    np.testing.assert_allclose(e[:3], [0.0, 1.0, 0.0], atol=1e-9)
    assert e[3] == pytest.approx(-(0.2 * np.log2(0.2) + 0.8 * np.log2(0.8)))


def test_disk_gain_matches_brute_force_and_area():
    spec = GridSpec((0.0, 0.0), 0.01, (120, 150))
    rng = np.random.default_rng(0)
    prob = rng.uniform(0.0, 1.0, spec.shape)
    pts = np.array([[0.505, 0.605], [0.015, 0.015], [1.455, 1.155], [0.755, 0.305]])
    radii = np.array([0.2, 0.3, 0.55, 0.0])
    gain = information_gain(prob, spec, pts, radii)
    # brute force on the grid grown by 0.6 m on every side: cells beyond it are unknown
    big = GridSpec((-0.6, -0.6), 0.01, (240, 270))
    x, y = big.centers()
    e = cell_entropy(regrid(prob, spec, big, 0.5))
    brute = [e[np.hypot(x - p[0], y - p[1]) <= r + 1e-9].sum()
             for p, r in zip(pts, radii, strict=True)]
    np.testing.assert_allclose(gain, brute, rtol=1e-12)
    # the disks at the corners reach past the grid: 1 bit for each cell beyond it
    inside = [cell_entropy(prob)[np.hypot(*(np.stack(spec.centers()) - p[:, None, None]))
                                 <= r + 1e-9].sum() for p, r in zip(pts, radii, strict=True)]
    assert gain[1] - inside[1] > 2000 and gain[0] == pytest.approx(inside[0], rel=1e-12)
    # an all-unknown grid gives 1 bit per cell: the disk area in cells, ≈ π r²
    flat = information_gain(np.full(spec.shape, 0.5), spec, pts[:1], [0.2])
    assert flat[0] == pytest.approx(np.pi * 20**2, rel=0.01)


def test_gain_radius_is_distance_to_estimated_edge():
    plate = Plate.rectangle(1.7, 1.0)
    r = gain_radius([[0.2, 0.5], [0.85, 0.5], [2.0, 0.5]], plate)
    np.testing.assert_allclose(r, [0.2, 0.5, 0.0])
    np.testing.assert_allclose(gain_radius([[0.2, 0.5]], None), [0.0])


def test_minmax_edge_cases():
    np.testing.assert_allclose(minmax_normalise([2.0, 4.0, 3.0]), [0.0, 1.0, 0.5])
    np.testing.assert_allclose(minmax_normalise([5.0]), [0.0])            # single candidate
    np.testing.assert_allclose(minmax_normalise([3.0, 3.0, 3.0]), [0.0, 0.0, 0.0])
    assert minmax_normalise([]).size == 0
    with pytest.raises(GeometryError):
        minmax_normalise([1.0, np.nan])


def test_utility_paper_form():
    # eq. 3.16 with (1 − α): near & poor vs far & rich
    u = utility([0.1, 1.1], [10.0, 30.0], alpha=0.7)
    np.testing.assert_allclose(u, [0.7, 0.3])
    u = utility([0.1, 1.1], [10.0, 30.0], alpha=0.2)
    np.testing.assert_allclose(u, [0.2, 0.8])
    # equal distances (step 1 of Fig. 3.10): only the gain differs
    u = utility([0.5, 0.5, 0.5], [1.0, 3.0, 2.0], alpha=0.7)
    np.testing.assert_allclose(u, [0.7, 1.0, 0.85])
    with pytest.raises(GeometryError, match="alpha"):
        utility([1.0], [1.0], alpha=1.5)


def test_argmax_ties_use_the_generator():
    values = [0.3, 0.9, 0.9, 0.1, 0.9]
    picks = {argmax_random_tie(values, np.random.default_rng(s)) for s in range(40)}
    assert picks == {1, 2, 4}
    a = [argmax_random_tie(values, np.random.default_rng(7)) for _ in range(3)]
    assert len(set(a)) == 1                                    # reproducible from the seed
    assert argmax_random_tie([0.1, 0.5, 0.2], np.random.default_rng(0)) == 1
    with pytest.raises(GeometryError):
        argmax_random_tie([], np.random.default_rng(0))
