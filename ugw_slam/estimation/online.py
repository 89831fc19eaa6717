"""Online estimation of the propagation model during an exploration.

`OnlinePropagation` is the sensing pipeline of `ugw explore` and `ugw live` with
propagation.online: it senses each record with the current model, keeps the records the maps
took (float32, in mapper order) and, at checkpoints of propagation.online_first, then ×2
mapped records, runs the offline estimation (`calibrate`, docs/results/propagation.md) on
them at the mapped sensor positions. An estimate is confident when the path is at least
MIN_PATH long, the relative standard error of c_g (the A0 group velocity at the burst's
centre frequency) is at most propagation.online_confidence, c_g lies within ±online_prior of
the stated one, and the previous estimate, from half the records, agrees (AGREEMENT). Until the
first confident estimate the clearance bound takes echo distances times 1 − online_prior
(`bound_scale`: the waves may be that much slower than the model, so the bound holds across
the prior; should that leave no valid frontier, `relax` widens it step by step up to the
stated model's); a confident estimate sets it to 1 and, if the model moved, the records are
sensed again with it (`revise`). After propagation.online_last records the model is kept and
the records are released. The positions must carry the true length scale, so this needs a
tracker; with the factor graph the graph estimates the echoes' distance scale instead
(`FactorGraphBackend.echo_scale`, reported by `SlamSession.echo_scale_report`).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.config import Config
from ugw_slam.core.errors import ConfigError
from ugw_slam.estimation.calibration import (
    Calibration,
    CalibrationError,
    a0_group_velocity,
    calibrate,
    propagation_json,
    stated_params,
)
from ugw_slam.physics.propagation import config_params
from ugw_slam.sensing.observation import EchoObservation
from ugw_slam.sensing.pipeline import SensingPipeline

FloatArray = NDArray[np.float64]

#: least sensor path [m] over the stored records before an estimate can be confident: the
#: distance scale is identified by how the echoes follow the motion (docs/decisions.md)
MIN_PATH = 0.5
#: two consecutive estimates of c_g agree when they differ by at most twice their combined
#: standard error, clipped to this range of shares (their scatter exceeds σ: decisions.md)
AGREEMENT = (0.01, 0.02)
#: checkpoint schedule: the next one after this many times the mapped records
GROWTH = 2.0
#: growth of the bound's scale when it leaves no valid frontier (`relax`)
RELAX_STEP = 0.05


@dataclass(frozen=True)
class Revision:
    """What a confident estimate changed: the records sensed with the new model (mapper
    order), or None when only the clearance bound's scale changed."""

    observations: list[EchoObservation] | None


@dataclass(frozen=True)
class Checkpoint:
    """One online estimate: what it saw, what it found, and what became of it."""

    records: int
    path_m: float
    a0_group_velocity_m_s: float | None
    a0_group_velocity_sigma_m_s: float | None
    revised: bool            # the bound or the model changed
    note: str                # why it was not confident, or what it changed
    wall_time_s: float


#: why a run with the EKF or dead reckoning keeps the stated model: the echoes' length scale
#: is what the estimate looks for, so positions smoothed on them cannot give it; the factor
#: graph estimates it as a variable instead (`SlamSession.echo_scale_report`)
NEEDS_TRACKER = ("poses from a pose backend without a distance-scale variable: positions "
                 "smoothed on the echoes cannot calibrate the echoes' scale (needs a tracker "
                 "or the factor graph)")


def online_pipeline(config: Config, tracked: bool = True
                    ) -> tuple[SensingPipeline | OnlinePropagation, OnlinePropagation | None]:
    """A run's sensing pipeline and its online estimate: an `OnlinePropagation` with
    propagation.online and tracker poses (`tracked`), else the configured pipeline and
    None (`NEEDS_TRACKER`)."""
    if config.propagation.online and tracked:
        online = OnlinePropagation(config)
        return online, online
    return SensingPipeline.from_config(config), None


class OnlinePropagation:
    """Sensing pipeline whose model is re-estimated from the mapped records (module
    docstring); `process`, `n_samples`, `sampling_rate` and `r_grid` are the current
    model's."""

    def __init__(self, config: Config) -> None:
        p = config.propagation
        self.config = config
        self.pipeline = SensingPipeline.from_config(config)
        self.stated_cg = a0_group_velocity(config, stated_params(config))
        self.prior, self.confidence = p.online_prior, p.online_confidence
        self.bound_scale = 1.0 - p.online_prior
        self.next_at, self.last = p.online_first, p.online_last
        self.records: list[NDArray[np.float32]] = []
        self.count = 0                       # records mapped so far
        self.kept = False                    # the model is final, the records released
        self.history: list[Checkpoint] = []
        self._previous: tuple[float, float] | None = None   # last plausible c_g, σ
        self.calibration: Calibration | None = None

    @property
    def n_samples(self) -> int:
        return self.pipeline.n_samples

    @property
    def sampling_rate(self) -> float:
        return self.pipeline.sampling_rate

    @property
    def r_grid(self) -> FloatArray:
        return self.pipeline.r_grid

    def process(self, signal: ArrayLike) -> EchoObservation:
        """The record sensed with the current model (SensingPipeline.process)."""
        return self.pipeline.process(signal)

    def mapped(self, signal: ArrayLike) -> None:
        """A record the maps took (in mapper order)."""
        self.count += 1
        if not self.kept:
            self.records.append(np.asarray(signal, dtype=np.float32)[:self.pipeline.n_samples])

    def due(self) -> bool:
        """A checkpoint is reached."""
        return not self.kept and self.count >= self.next_at

    def revise(self, positions: ArrayLike) -> Revision | None:
        """The checkpoint's estimate at the mapped sensor positions (N, 2); a `Revision`
        when the clearance bound or the model changed, else None."""
        xy = np.asarray(positions, dtype=float).reshape(-1, 2)
        n = min(len(xy), len(self.records))
        xy, start = xy[:n], time.perf_counter()
        path = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if n > 1 else 0.0
        self.next_at = max(int(np.ceil(GROWTH * self.count)), self.count + 1)
        cg = sigma = None
        revision, note = None, ""
        if path < MIN_PATH:
            note = f"path {path:.2f} m < {MIN_PATH:g} m"
        else:
            try:
                cal = calibrate(self.config, np.asarray(self.records[:n], dtype=float), xy)
            except (CalibrationError, ConfigError) as exc:   # ConfigError: a model outside
                note = str(exc)                               # what [propagation] admits
            else:
                cg, sigma = cal.a0_group_velocity, cal.a0_group_velocity_sigma
                note = self._judge(cg, sigma)
                if not note:
                    revision, note = self._apply(cal)
        if self.count >= self.last:
            self.kept, self.records = True, []
        self.history.append(Checkpoint(n, path, cg, sigma, revision is not None, note,
                                       time.perf_counter() - start))
        return revision

    def relax(self, positions: ArrayLike) -> bool:
        """No valid frontier is left under the conservative bound before a confident
        estimate (waves faster than the model leave the disks near the start inside the
        margin): the bound's scale grows by RELAX_STEP, at most to 1 (the stated model's
        bound). True when it grew; the checkpoint history says so."""
        if self.bound_scale >= 1.0:
            return False
        self.bound_scale = min(1.0, round(self.bound_scale + RELAX_STEP, 6))
        xy = np.asarray(positions, dtype=float).reshape(-1, 2)
        path = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0
        self.history.append(Checkpoint(
            len(xy), path, None, None, True,
            f"no valid frontier: the bound takes its distances × {self.bound_scale:.2f}", 0.0))
        return True

    def _judge(self, cg: float, sigma: float) -> str:
        """Why the estimate c_g ± σ is not confident (module docstring); "" when it is."""
        previous, self._previous = self._previous, None
        if sigma > self.confidence * cg:
            return f"σ(c_g) {100 * sigma / cg:.2f} % > {100 * self.confidence:g} %"
        if abs(cg / self.stated_cg - 1.0) > self.prior:
            return (f"c_g {cg:.0f} m/s outside ±{100 * self.prior:g} % of the stated "
                    f"{self.stated_cg:.0f} m/s")
        self._previous = (cg, sigma)
        if previous is None:
            return "first plausible estimate: waits for one that agrees"
        tolerance = float(np.clip(2.0 * np.hypot(sigma, previous[1]),
                                  AGREEMENT[0] * cg, AGREEMENT[1] * cg))
        if abs(cg - previous[0]) > tolerance:
            return (f"differs from the previous {previous[0]:.0f} ± {previous[1]:.0f} m/s by "
                    f"more than {tolerance:.0f} m/s")
        return ""

    def _apply(self, cal: Calibration) -> tuple[Revision | None, str]:
        """Take a confident estimate: bound scale 1 and, if it moved, the new model with
        the records sensed with it."""
        if config_params(cal.config) != config_params(self.config):
            self.bound_scale = 1.0
            self.config, self.calibration = cal.config, cal
            self.pipeline = SensingPipeline.from_config(cal.config)
            return Revision(cal.observations), "model changed"
        if self.bound_scale != 1.0:
            self.bound_scale = 1.0
            return Revision(None), "model confirmed: the bound takes its distances"
        return None, "model confirmed"

    def report(self) -> dict[str, Any]:
        """result.json's `propagation` (docs/result-format.md): the model in use at the end
        (estimated: the last one applied) and `online`, the checkpoints."""
        out = propagation_json(self.config, self.calibration)
        out["online"] = {"skipped_because": None, "bound_scale": self.bound_scale,
                         "records_mapped": self.count, "model_kept": self.kept,
                         "checkpoints": [asdict(c) for c in self.history]}
        return out
