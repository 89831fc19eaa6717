"""In-plate points grid (ch. 4): the written-down inverse models, the soft mask Q̂, and the
self-correction after a misdetected, too-long first echo (compared with the ch. 3 grid)."""

from __future__ import annotations

import numpy as np
from mapping_synth import lawnmower_world, synthetic_observation
from scipy.special import ndtr

from ugw_slam.core.config import Config
from ugw_slam.core.geometry import Plate, plate_to_world
from ugw_slam.evaluation.coverage import coverage
from ugw_slam.mapping.beamforming import BeamformingMap
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.inplate import InPlateGrid
from ugw_slam.mapping.mapper import PlateMapper
from ugw_slam.mapping.masks import Q_LEVELS, q_steps, soft_mask_q

BETA, SIGMA, GAMMA = 0.2, 0.02, 0.8
W, H, ANGLE, ORIGIN = 1.2, 0.8, 12.0, (0.35, -0.2)


def small_grid(reach: float = 0.5) -> InPlateGrid:
    return InPlateGrid(GridSpec((0.0, 0.0), 0.005, (200, 200)), beta=BETA, sigma=SIGMA,
                       clamp=6.0, threshold=0.3, doa_outside=GAMMA, doa_reach=reach)


def test_disk_model_closed_form() -> None:
    g = small_grid()
    assert np.allclose(g.probability, 0.5)
    p, d_star = np.array([0.5025, 0.5025]), 0.3
    g.update(p, d_star)
    x, y = g.spec.centers()
    d = np.hypot(x - p[0], y - p[1])
    expected = 0.5 - (0.5 - BETA) * ndtr((d_star - 2 * SIGMA - d) / SIGMA)
    near = d <= d_star + 6 * SIGMA
    assert np.max(np.abs(g.probability[near] - expected[near])) < 0.005
    assert np.all(g.probability[~near] == 0.5)
    assert np.isclose(g.probability[100, 100], BETA, atol=1e-4)   # deep inside: β
    assert g.in_plate[d < d_star - 4 * SIGMA].all()               # one echo labels (< 0.3)
    assert not g.in_plate[d > d_star - SIGMA].any()               # but not near the circle


def test_doa_model_marks_cells_beyond_the_attributed_edge_outside() -> None:
    g = small_grid(reach=0.3)
    p, d_star = np.array([0.5, 0.5]), 0.2
    # estimated rectangle: the side with normal θ = 0 is nearest (0.22 m), the others ≥ 0.4 m
    r = np.array([0.5 + 0.22, 0.5 + 0.4, -0.5 + 0.45, -0.5 + 0.4])
    theta = np.arange(4) * np.pi / 2
    g.update(p, d_star, (r, theta))
    x, y = g.spec.centers()
    d = np.hypot(x - p[0], y - p[1])
    s = (x - p[0]) - d_star  # signed distance beyond the line x = p_x + d* (measured d*)
    far = (s > 5 * SIGMA) & (d <= d_star + 0.3)
    assert np.allclose(g.probability[far], GAMMA, atol=1e-3)  # γ far beyond the edge line
    expected = 0.5 + 0.5 * (2 * GAMMA - 1) * ndtr(s / SIGMA - 1.0)
    band = (np.abs(s - SIGMA) < 2 * SIGMA) & (np.abs(y - p[1]) > 0.25) & (d <= d_star + 0.3)
    assert np.max(np.abs(g.probability[band] - expected[band])) < 0.005
    assert np.all(g.probability[d > d_star + 0.3 + 0.01] == 0.5)  # reach limits the model
    assert np.all(g.probability[(x < p[0] - d_star - 6 * SIGMA)] == 0.5)  # other sides: no


def test_soft_mask_q_levels() -> None:
    spec = GridSpec((-1.0, -1.0), 0.01, (200, 200))
    values = np.full(spec.shape, 0.5)
    x, y = spec.centers()
    values[(np.abs(x) < 0.2) & (np.abs(y) < 0.2)] = 0.05   # confidently in-plate square
    values[(np.abs(x - 0.5) < 0.05) & (np.abs(y) < 0.05)] = 0.25  # weakly in-plate blob
    bmap = BeamformingMap.for_grid(spec, theta_step=np.deg2rad(1.0), r_step=0.005,
                                   max_range=1.0)
    steps = q_steps([values < t for t in Q_LEVELS], spec, bmap)
    q = soft_mask_q(steps, bmap)
    row = q[0]  # θ = 0: lines x = r
    r = bmap.line_r()[0]
    assert np.all(row[r < 0.19] == 0.0)                        # square beyond the line
    assert np.all(row[(r > 0.2) & (r < 0.54)] == 0.5)           # only the 0.25 blob beyond
    assert np.all(row[r > 0.55] == 1.0)                        # nothing in-plate beyond
    assert np.all(np.diff(q, axis=1) >= 0)                     # Q̂ never falls with r


def _run(kind: str, first_bad: bool) -> tuple[float, float, PlateMapper, Plate]:
    """ONE misdetected, too-long first echo (0.35 m instead of 0.2 m, near the right edge)
    then a correct lawn-mower path; error coverage right after it and at the end."""
    plate = Plate.rectangle(W, H, np.deg2rad(ANGLE), ORIGIN)
    p0 = plate_to_world([[W - 0.2, H / 2]], np.deg2rad(ANGLE), ORIGIN)[0]
    path = lawnmower_world(W, H, ANGLE, ORIGIN, step=0.1, lane=0.2)[::-1]
    # both grids labelled at the ch. 4 threshold 0.3 so that one echo can label a cell
    # (with δ = β = 0.2 a single ch. 3 update stays exactly at 0.2)
    cfg = Config().replace(**{"mapping.delta": 0.3})
    spec = GridSpec.around(p0, 2.2, 0.01)
    mapper = PlateMapper(cfg, spec, kind)
    rng = np.random.default_rng(0)
    bad = synthetic_observation(plate, p0, rng, first_echo=0.35)
    if first_bad:
        mapper.update(p0, bad)
    else:
        for p in path:
            mapper.update(p, synthetic_observation(plate, p, rng))
        mapper.update(p0, bad)
    before = coverage(mapper.in_plate, spec, plate)[1]
    previous = mapper.probability.copy()
    for p in path:
        mapper.update(p, synthetic_observation(plate, p, rng))
    after = coverage(mapper.in_plate, spec, plate)[1]
    if kind == "occupancy":  # the ch. 3 ISM never exceeds 0.5: no cell value ever rises
        assert np.all(mapper.probability <= previous + 1e-9)
    return before, after, mapper, plate


def test_inplate_grid_corrects_a_misdetected_echo_and_occupancy_grid_cannot() -> None:
    b_in, a_in, m_in, plate = _run("inplate", first_bad=True)
    b_oc, a_oc, m_oc, _ = _run("occupancy", first_bad=True)
    print(f"\nerror coverage after one too-long echo -> after the correct path: "
          f"in-plate grid {b_in:.4f} -> {a_in:.4f}; occupancy grid {b_oc:.4f} -> {a_oc:.4f}")
    assert b_in > 0.02 and b_oc > 0.02          # the echo wrongly labelled cells in-plate
    assert a_in < 0.1 * b_in                    # ch. 4: driven back down
    assert a_oc >= b_oc                         # ch. 3: cannot recover
    # and the consequence for the estimate: F filtered the true edge, Q̂ did not
    from ugw_slam.mapping.rectangle import rectangle_errors
    assert rectangle_errors(m_in.estimate(), plate)[0] < 0.01
    assert rectangle_errors(m_oc.estimate(), plate)[0] > 0.1


def test_late_misdetection_is_outvoted_by_accumulated_doa_evidence() -> None:
    b_in, a_in, _, _ = _run("inplate", first_bad=False)
    b_oc, a_oc, _, _ = _run("occupancy", first_bad=False)
    print(f"\nlate misdetection, error coverage: in-plate grid {b_in:.4f} -> {a_in:.4f}; "
          f"occupancy grid {b_oc:.4f} -> {a_oc:.4f}")
    assert b_in < 0.002 and a_in < 0.002
    assert b_oc > 0.02 and a_oc >= b_oc


def test_gate_keeps_disk_votes_inside_the_estimate() -> None:
    g = small_grid(reach=0.0)
    p, d_star = np.array([0.5, 0.5]), 0.35  # echo longer than the estimated nearest side
    r = np.array([0.5 + 0.2, 0.5 + 0.4, -0.5 + 0.45, -0.5 + 0.4])
    g.update(p, d_star, (r, np.arange(4) * np.pi / 2))
    x, _ = g.spec.centers()
    assert np.all(g.probability[x > 0.7 + 1e-9] >= 0.5)       # nothing in-plate beyond M̂
    assert g.in_plate[(x < 0.65) & (x > 0.6)].any()            # the disk still votes inside
