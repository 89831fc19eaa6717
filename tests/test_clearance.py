"""The echo gate and its offline replay (ugw_slam.mapping.clearance)."""

import dataclasses

import numpy as np
import pytest

from explorer.loop import ExplorationRun
from ugw_slam.config import Config
from ugw_slam.mapping.clearance import ClearanceGrid, admits, gate_echoes
from ugw_slam.mapping.grid import GridSpec

SPEC = GridSpec((0.0, 0.0), 0.01, (100, 100))


def test_gate_drops_an_echo_above_the_lipschitz_bound() -> None:
    grid = ClearanceGrid(SPEC)
    grid.update([0.5, 0.5], 0.20)
    # 5 cm away the edge can be at most 0.25 m away; the gate allows 3 cm on top
    assert admits(grid, [0.55, 0.5], 0.279, gate=0.03)
    assert not admits(grid, [0.55, 0.5], 0.281, gate=0.03)
    assert admits(grid, [0.55, 0.5], None, gate=0.03)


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
    run = ExplorationRun(cfg, None, None)
    seen: list[tuple[np.ndarray, float | None, float | None]] = []
    gate = run.gate

    def recording_gate(obs):  # type: ignore[no-untyped-def]
        out = gate(obs)
        seen.append((run.sensor_est.copy(), obs.first_echo, out.first_echo))
        return out

    run.gate = recording_gate  # type: ignore[method-assign]
    run.run(progress=False)
    xy = np.array([s[0] for s in seen])
    replay = gate_echoes(run.spec, xy, [s[1] for s in seen], cfg.explorer.echo_gate,
                         cfg.explorer.echo_tolerance)
    assert replay == [s[2] for s in seen]
    assert sum(s[1] is not None and s[2] is None for s in seen) >= 1  # the gate did act


def test_gate_echoes_checks_lengths() -> None:
    with pytest.raises(ValueError, match="3 positions but 2 echoes"):
        gate_echoes(SPEC, np.zeros((3, 2)), [0.1, 0.2], 0.03, 0.02)


def test_dataclass_replace_keeps_the_rest() -> None:
    """Offline gating replaces only first_echo (the correlation stays for the beamforming)."""
    from ugw_slam.observation import EchoObservation

    obs = EchoObservation(np.arange(3.0), np.ones(3), np.ones(3), 0.2)
    gated = dataclasses.replace(obs, first_echo=None)
    assert gated.first_echo is None and gated.envelope is obs.envelope
