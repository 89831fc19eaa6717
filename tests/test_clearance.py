"""The echo gate and its offline replay (ugw_slam.mapping.clearance)."""

import dataclasses

import numpy as np
import pytest

from explorer.sim.run import build
from ugw_slam.core.config import Config
from ugw_slam.mapping.clearance import ClearanceGrid, gate_echoes, start_order
from ugw_slam.mapping.grid import GridSpec

SPEC = GridSpec((0.0, 0.0), 0.01, (100, 100))
GATE = 0.03


def offered(echoes: list[float], step: float = 0.02, x0: float = 0.2) -> list:
    """Verdicts on echoes taken every `step` along y = 0.5 from x0, in order."""
    grid = ClearanceGrid(SPEC, tolerance=0.02)
    return [grid.offer([x0 + k * step, 0.5], e, GATE) for k, e in enumerate(echoes)]


def test_gate_drops_an_echo_above_the_lipschitz_bound() -> None:
    for echo, dropped in ((0.279, False), (0.281, True)):
        grid = ClearanceGrid(SPEC)
        grid.update([0.5, 0.5], 0.20)
        # 5 cm away the edge can be at most 0.25 m away; the gate allows 3 cm on top
        verdict = grid.offer([0.55, 0.5], echo, gate=GATE)
        assert verdict.dropped is dropped and (verdict.mapped is None) is dropped
    assert ClearanceGrid(SPEC).offer([0.55, 0.5], None, gate=GATE).mapped is None


def test_a_too_long_echo_among_true_ones_is_dropped() -> None:
    """Moving away from an edge at x = 0 (the edge distance is x): 10 cm too long at x = 0.3
    is above the bound d*_k + |s − s_k| + gate of every earlier echo."""
    xs = 0.2 + 0.02 * np.arange(10)
    echoes = list(xs)
    echoes[5] += 0.10
    verdicts = offered(echoes)
    assert verdicts[5].dropped
    assert all(v.mapped == pytest.approx(x)
               for k, (v, x) in enumerate(zip(verdicts, xs, strict=True)) if k != 5)


def test_one_too_short_echo_does_not_veto_the_true_ones_after_it() -> None:
    """With the bound of every earlier echo, d* = 0.15 at x = 0.3 would have dropped every
    true echo after it while the sensor moves away from the edge (x > 0.15 + |x − 0.3| + 3 cm
    for all x > 0.3). Here the gate asks the nearest echoes: the short one is disputed as
    too short (not mapped) and takes no part in the upper bound, the true ones are mapped."""
    xs = 0.2 + 0.02 * np.arange(20)
    echoes = list(xs)
    echoes[5] = 0.15
    verdicts = offered(echoes)
    assert verdicts[5].mapped is None and not verdicts[5].dropped
    assert all(v.mapped == pytest.approx(x)
               for k, (v, x) in enumerate(zip(verdicts, xs, strict=True)) if k != 5)


def test_a_run_of_far_edge_echoes_does_not_out_vote_the_true_one_after_it() -> None:
    """Near an edge the nearest echo may be missed and a farther edge heard for several
    measurements in a row (consistent with each other). Those are dropped or disputed, the
    true echo after them is mapped, and a far-edge echo after that is dropped again."""
    xs = 0.2 + 0.02 * np.arange(14)
    echoes = list(xs)
    for k in range(6, 10):
        echoes[k] = 0.60 - 0.02 * (k - 6)       # a farther edge, approached
    verdicts = offered(echoes)
    assert all(v.mapped is None for v in verdicts[6:10])
    assert verdicts[10].mapped == pytest.approx(xs[10])
    assert verdicts[11].mapped == pytest.approx(xs[11])
    grid = ClearanceGrid(SPEC, tolerance=0.02)
    for k, e in enumerate(echoes[:12]):
        grid.offer([0.2 + 0.02 * k, 0.5], e, GATE)
    assert grid.offer([0.2 + 0.02 * 12, 0.5], 0.56, GATE).dropped


def test_a_run_of_dropped_echoes_does_not_crowd_out_the_true_ones() -> None:
    """Closer than the blind range the nearest echo vanishes and the detector hears a
    farther edge, measurement after measurement, consistent with each other. Dropped echoes
    take no part in the bound, so the run stays dropped however long it lasts (asked, the
    dropped ones filled the nearest echoes and let the fifth miss in)."""
    xs = 0.2 + 0.02 * np.arange(18)
    echoes = [*xs[:6], *[0.60] * 12]            # a farther edge, parallel to the path
    verdicts = offered(echoes)
    assert all(v.dropped for v in verdicts[6:])


def test_a_clipped_disk_is_retracted_by_its_echo_as_heard() -> None:
    """A too-long echo within the gate is clipped to the bound d_0 + |s − s_0| before it
    enters the hull; the next echo is tested against the echo heard, not the clipped disk:
    0.25 > 0.20 + 0.02 + 2 · 0.005 retracts it, although 0.23 (clipped) would pass."""
    grid = ClearanceGrid(SPEC, tolerance=0.005)
    grid.update([0.50, 0.5], 0.20, tag=0)
    verdict = grid.offer([0.53, 0.5], 0.25, GATE, tag=1)
    assert verdict.mapped == pytest.approx(0.25) and verdict.retracted == 0
    assert grid.clearance([[0.53, 0.5]])[0] == pytest.approx(0.23 - 0.005, abs=0.002)
    assert grid.offer([0.55, 0.5], 0.20, GATE, tag=2).retracted == 1
    assert grid.retracted_tags == [1]           # the caller learns which echo was taken back
    assert grid.clearance([[0.53, 0.5]])[0] == pytest.approx(0.20 - 0.005, abs=0.002)


def test_an_echo_too_long_for_one_neighbour_is_dropped_and_leaves_the_hull_alone() -> None:
    """An edge at x = 0.7: 0.29 m at x = 0.55 is above the bound 0.20 + 0.05 + gate of the
    echo at x = 0.50, though not above the two farther ones' (0.25 + 0.10, 0.30 + 0.15):
    dropped, and the hull is unchanged (folded in clipped to 0.25, it pushed K 10 cm past
    the edge; disputed echoes folded in one after another made K creep beyond the edge with
    the sensor)."""
    grid = ClearanceGrid(SPEC, tolerance=0.02)
    for x in (0.40, 0.45, 0.50):
        grid.update([x, 0.5], 0.70 - x)
    before = grid.clearance([[0.75, 0.5]])[0]
    verdict = grid.offer([0.55, 0.5], 0.29, GATE)
    assert verdict.dropped and verdict.mapped is None
    assert grid.clearance([[0.75, 0.5]])[0] == before


def test_a_retracted_echo_no_longer_votes() -> None:
    """The too-long 0.25 at x = 0.53, retracted by the next echo, no longer bounds the edge
    distance from below: the largest lower bound at x = 0.56 is 0.20 − 0.01 of the echo at
    x = 0.55 (0.25 − 0.03 while the retracted one voted)."""
    grid = ClearanceGrid(SPEC, tolerance=0.005)
    grid.update([0.50, 0.5], 0.20)
    grid.offer([0.53, 0.5], 0.25, GATE)
    assert grid.lower_bound([0.56, 0.5]) == pytest.approx(0.22)
    assert grid.offer([0.55, 0.5], 0.20, GATE).retracted == 1
    assert grid.lower_bound([0.56, 0.5]) == pytest.approx(0.19)
    assert grid.upper_bound([0.56, 0.5]) == pytest.approx(0.21)


def test_the_start_measurements_are_heard_median_first() -> None:
    assert start_order([0.077, 0.2, 0.201]) == [1, 2, 0]
    assert start_order([None, 0.5, 0.2, 0.21]) == [3, 2, 1, 0]
    assert start_order([None, None]) == [0, 1]
    # a too-short first echo at the start, then two true ones at the same position
    xy = np.full((3, 2), 0.5)
    assert gate_echoes(SPEC, xy, [0.077, 0.2, 0.201], GATE, 0.02, start=3) == [None, 0.2, 0.201]
    # heard in the order taken, the short one would be the only voter on the next one
    assert gate_echoes(SPEC, xy, [0.077, 0.2, 0.201], GATE, 0.02, start=1)[1] is None


def test_a_too_long_echo_is_retracted_by_the_next_one() -> None:
    """d_p > d + |s − s_p| + 2·tolerance retracts the previous disk from the hull."""
    grid = ClearanceGrid(SPEC, tolerance=0.02)
    grid.update([0.5, 0.5], 0.20)
    before = grid.clearance([[0.6, 0.5]])[0]
    # 10 cm on, the bound allows up to 0.30 m: a too-long 0.30 passes and widens the hull
    assert grid.update([0.6, 0.5], 0.30) == 0
    widened = grid.clearance([[0.6, 0.5]])[0]
    assert widened == pytest.approx(0.28, abs=0.01)
    # the next echo, 2 cm on, says 0.18 m: 0.30 > 0.18 + 0.02 + 2 * 0.02, so 0.30 goes
    assert grid.update([0.62, 0.5], 0.18) == 1
    assert grid.clearance([[0.6, 0.5]])[0] < widened - 0.1
    assert grid.update([0.64, 0.5], 0.17) == 0          # consistent: kept
    assert before < 0.1


def test_gate_echoes_replays_the_loop_decisions() -> None:
    """The loop's own gate decisions over a run equal the offline replay over its inputs."""
    cfg = Config().replace(**{"plate.width": 0.8, "plate.height": 0.5,
                              "explorer.echo_gate": 0.0, "seed": 3})
    run = build(cfg)
    log = run.explorer.run()
    maps = run.maps
    # every measurement was mapped, in the order taken: the log's echoes are the ones the
    # gate heard, the maps' observations hold them as it passed them
    assert maps.mapper.count == len(maps.gated) == len(log.echo_m) > 0
    heard, mapped = log.echo_m, [obs.first_echo for obs in maps.gated]
    ex = cfg.explorer
    replay = gate_echoes(maps.spec, np.array(maps.mapper.positions), heard, ex.echo_gate,
                         ex.echo_tolerance, ex.bootstrap_measurements)
    assert replay == mapped
    assert sum(h is not None and m is None for h, m in zip(heard, mapped, strict=True)) >= 1


def test_gate_echoes_checks_lengths() -> None:
    with pytest.raises(ValueError, match="3 positions but 2 echoes"):
        gate_echoes(SPEC, np.zeros((3, 2)), [0.1, 0.2], 0.03, 0.02)


def test_dataclass_replace_keeps_the_rest() -> None:
    """Offline gating replaces only first_echo (the correlation stays for the beamforming)."""
    from ugw_slam.sensing.observation import EchoObservation

    obs = EchoObservation(np.arange(3.0), np.ones(3), np.ones(3), 0.2)
    gated = dataclasses.replace(obs, first_echo=None)
    assert gated.first_echo is None and gated.envelope is obs.envelope


def test_echoes_lists_the_mapped_echoes_as_heard() -> None:
    grid = ClearanceGrid(SPEC, tolerance=0.02)
    assert grid.echoes().shape == (0, 3)
    grid.update([0.5, 0.5], 0.30)
    grid.update([0.52, 0.5], 0.05, short=True)      # folded into K, not mapped: not listed
    grid.update([0.54, 0.5], 0.40)                   # clipped to 0.34 in K, listed as heard
    assert np.allclose(grid.echoes(), [[0.5, 0.5, 0.30], [0.54, 0.5, 0.40]])


def test_a_single_vetoer_loses_the_vote_of_a_too_short_echo() -> None:
    """Edge at x = 0, the sensor moving away from it 2 cm per measurement: the true echo is
    x. A too-short 0.214 m at x = 0.30 passes (the second largest lower bound is 0.26 − 0.02
    − 0.02, minus the gate) and then drops each true echo after it alone: 0.32 > 0.214 +
    0.02 + gate, while the true echoes' bounds (0.28 + 0.04 + gate, ...) let it pass. Its
    MINORITY_VETOES-th veto takes its vote, so the next true echo is mapped again."""
    grid = ClearanceGrid(SPEC, tolerance=0.005)
    for k, x in enumerate((0.20, 0.22, 0.24, 0.26, 0.28)):
        assert grid.offer([x, 0.5], x, GATE, tag=k).mapped == pytest.approx(x)
    assert grid.offer([0.30, 0.5], 0.214, GATE, tag=5).mapped == pytest.approx(0.214)
    verdicts = [grid.offer([x, 0.5], x, GATE, tag=6 + k)
                for k, x in enumerate((0.32, 0.34, 0.36))]
    assert all(v.dropped for v in verdicts) and grid.unvoted_tags == [5]
    assert grid.offer([0.38, 0.5], 0.38, GATE, tag=9).mapped == pytest.approx(0.38)
    # the disk stays in K: the clearance at x = 0.30 is still at least 0.214 − tolerance
    assert grid.clearance([[0.30, 0.5]])[0] >= 0.214 - 0.005 - 1e-9


def test_two_too_short_echoes_vetoing_together_lose_their_votes() -> None:
    """As above with a second too-short echo, 0.234 m at x = 0.32 (mapped too): the true
    echoes after them are dropped by both, 2 of the 6 neighbours asked, while the other 4 let
    them pass; after MINORITY_VETOES such drops both lose their votes."""
    grid = ClearanceGrid(SPEC, tolerance=0.005)
    for k, x in enumerate((0.20, 0.22, 0.24, 0.26, 0.28)):
        grid.offer([x, 0.5], x, GATE, tag=k)
    assert grid.offer([0.30, 0.5], 0.214, GATE, tag=5).mapped is not None
    assert grid.offer([0.32, 0.5], 0.234, GATE, tag=6).mapped is not None
    verdicts = [grid.offer([x, 0.5], x, GATE) for x in (0.34, 0.36, 0.38)]
    assert all(v.dropped for v in verdicts) and sorted(grid.unvoted_tags) == [5, 6]
    assert grid.offer([0.40, 0.5], 0.40, GATE).mapped == pytest.approx(0.40)


def test_a_too_long_run_vetoed_by_several_echoes_keeps_being_dropped() -> None:
    """The same walk with a farther edge heard instead (true + 0.2 m, the nearest echo
    missed): every true echo behind vetoes it, so no vote is taken and all are dropped."""
    grid = ClearanceGrid(SPEC, tolerance=0.005)
    for k, x in enumerate((0.20, 0.22, 0.24, 0.26, 0.28)):
        grid.offer([x, 0.5], x, GATE, tag=k)
    verdicts = [grid.offer([x, 0.5], x + 0.2, GATE) for x in np.arange(0.30, 0.50, 0.02)]
    assert all(v.dropped for v in verdicts) and grid.unvoted_tags == []
