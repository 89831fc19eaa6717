"""Safety checks of one exploration run under faults (beyond the thesis).

The thesis assumes a working tracker and DAQ. Here every measurement passes three checks
(record, pose, consistency; `Safeguard` lists them) before it reaches the mapper, and the run
stops safely when they keep failing: "signal_lost", "tracker_lost" or
"inconsistent_estimate". docs/decisions.md says why it stops rather than falling back;
docs/reliability.md gives the reasoning and the measured cost.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.config import ExplorerConfig
from ugw_slam.core.errors import SignalError
from ugw_slam.sensing.observation import EchoObservation

_DEFAULTS = ExplorerConfig()

FloatArray = NDArray[np.float64]

STOP_SIGNAL_LOST = "signal_lost"
STOP_TRACKER_LOST = "tracker_lost"
STOP_INCONSISTENT = "inconsistent_estimate"
#: consecutive mutually consistent tracker readings that re-set a (wrong) anchor
REANCHOR_AGREEMENTS = 2


class Pipeline(Protocol):
    def process(self, signal: ArrayLike) -> EchoObservation: ...


@dataclass
class _Chain:
    """A tracker reading `xy` taken at sensor path length `travel`, and the drive commands
    since: their summed displacement `moved` and path length `commanded`."""

    xy: FloatArray
    travel: float
    moved: FloatArray = field(default_factory=lambda: np.zeros(2))
    commanded: float = 0.0

    @property
    def predicted(self) -> FloatArray:
        return self.xy + self.moved

    def add(self, delta: FloatArray, travelled: float) -> None:
        self.moved = self.moved + delta
        self.commanded += float(travelled)

    def admits(self, p: FloatArray, travelled: float, tolerance: float) -> bool:
        """|p − (xy + Σ δ)| ≤ tolerance + u, u = (s − travel) − Σ|δ|: the path the drive
        commands account for went their way, the rest (u; none in the engine) any way.
        Without a reported command this is the path-length bound |p − xy| ≤ s − travel +
        tolerance."""
        unexplained = max(travelled - self.travel - self.commanded, 0.0)
        return float(np.hypot(*(p - self.predicted))) <= tolerance + unexplained


@dataclass
class Safeguard:
    """The checks of one run; `stop_reason` says when to stop.

    - Record: a record the sensing pipeline refuses (SignalError: NaN samples, clipping, an
      empty or constant record) is a lost measurement: no echo, nothing mapped.
      `explorer.max_lost_records` lost records in a row stop the run ("signal_lost").
    - Pose (ground-truth mode, a tracker): a LOST reading (NaN) is not mapped. A reading is
      a pose jump, and is not mapped either, when it lies farther than
      `explorer.pose_jump_tolerance` from where the commanded motion since the last accepted
      reading put the sensor: |p_k − (p_j + Σ δ)| ≤ tolerance, δ the displacement of each
      drive command (`drove`). The sensor cannot move farther than its path length, and not
      in another direction than it was driven; the older test, |p_k − p_j| ≤ s_k − s_j +
      tolerance, let a 7.6 cm jump through after one refused reading (docs/decisions.md).
      The position the planner uses is then that prediction, p_j + Σ δ. A jump small enough
      to pass would make every later correct reading look like a jump, so the anchor is
      re-set when REANCHOR_AGREEMENTS consecutive readings agree with each other by the same
      test and move by at least half the travel between them (a frozen tracker, repeating
      one position, never agrees); the re-anchoring reading itself is not mapped
      (`reanchored`): three jumps in a row that agreed re-anchored 7.7 cm off once, and the
      next readings took the anchor back, but the disk mapped there stayed in the hull
      (docs/decisions.md). `explorer.max_pose_losses` measurements in a row without
      an accepted pose stop the run ("tracker_lost"). The residuals p_k − (p_j + Σ δ) of the
      accepted readings give the tracker's position spread (`pose_spread`), by which the
      planner widens its safety margin.
    - Consistency: `explorer.max_rejected_echoes` first echoes in a row rejected (the robot
      then drives without an accepted echo, typically because a wrong echo that passed the
      gate made the earlier ones look short), or over the last
      `explorer.consistency_window` mapped measurements, a share of rejected first echoes
      (dropped by the loop's echo gate, or a clearance disk retracted) above
      `explorer.max_rejected_echo_share`, or over the last window of tracker readings a
      share of pose jumps above `explorer.max_pose_jump_share`, stops the run
      ("inconsistent_estimate").
    """

    last_xy: FloatArray                   # last accepted sensor position (world frame)
    # the bounds default to the explorer section's (one source: ugw_slam.core.config)
    pose_jump_tolerance: float = _DEFAULTS.pose_jump_tolerance
    max_pose_losses: int = _DEFAULTS.max_pose_losses
    max_lost_records: int = _DEFAULTS.max_lost_records
    window: int = _DEFAULTS.consistency_window
    max_rejected_echo_share: float = _DEFAULTS.max_rejected_echo_share
    max_pose_jump_share: float = _DEFAULTS.max_pose_jump_share
    lost_records: int = 0
    lost_poses: int = 0
    pose_jumps: int = 0
    consecutive_lost_records: int = 0
    consecutive_pose_losses: int = 0
    max_rejected_echoes: int = _DEFAULTS.max_rejected_echoes
    consecutive_rejected_echoes: int = 0
    reanchors: int = 0
    reanchored: bool = False              # the last accepted reading re-set the anchor
    last_signal_error: str = ""
    _echo_rejected: deque[bool] = field(init=False, repr=False)
    _jumped: deque[bool] = field(init=False, repr=False)
    _residual_sq: float = field(default=0.0, init=False, repr=False)  # Σ|r|², accepted ones
    _residual_n: int = field(default=0, init=False, repr=False)
    _anchor: _Chain = field(init=False, repr=False)            # the last accepted reading
    _previous: _Chain | None = field(default=None, init=False, repr=False)
    _agreements: int = field(default=0, init=False, repr=False)

    def __post_init__(self) -> None:
        self.last_xy = np.asarray(self.last_xy, dtype=float).copy()
        self._echo_rejected = deque(maxlen=self.window)
        self._jumped = deque(maxlen=self.window)
        self._anchor = _Chain(self.last_xy.copy(), 0.0)

    @classmethod
    def from_config(cls, ex: ExplorerConfig, start_xy: ArrayLike) -> Safeguard:
        """The checks with the explorer section's bounds, starting at the known start."""
        return cls(np.asarray(start_xy, dtype=float), ex.pose_jump_tolerance,
                   ex.max_pose_losses, ex.max_lost_records, ex.consistency_window,
                   ex.max_rejected_echo_share, ex.max_pose_jump_share,
                   max_rejected_echoes=ex.max_rejected_echoes)

    def observe(self, pipeline: Pipeline, signal: ArrayLike) -> EchoObservation | None:
        """The pipeline's observation of `signal`, or None for a record it refuses."""
        try:
            obs = pipeline.process(signal)
        except SignalError as exc:
            self.lost_records += 1
            self.consecutive_lost_records += 1
            self.last_signal_error = str(exc)
            return None
        self.consecutive_lost_records = 0
        return obs

    @property
    def predicted(self) -> FloatArray:
        """Where the drive commands since the last accepted reading put the sensor."""
        return self._anchor.predicted

    def drove(self, target: ArrayLike, travelled: float) -> None:
        """A drive command moved the sensor by `travelled` of path towards `target`: the
        displacement δ = min(1, travelled / |t − p̂|)·(t − p̂) from the prediction p̂ joins
        the predictions."""
        to = np.asarray(target, dtype=float) - self._anchor.predicted
        d = float(np.hypot(*to))
        delta = to * min(1.0, travelled / d) if d > 0.0 else to
        for chain in (self._anchor, self._previous):
            if chain is not None:
                chain.add(delta, travelled)

    def check_pose(self, tracked_xy: ArrayLike, travelled: float) -> FloatArray | None:
        """The tracked sensor position if it is plausible, None when it is LOST (NaN) or a
        jump, farther from the prediction than `_Chain.admits` allows (class docstring, also
        for the re-anchoring); `travelled` is the sensor path length so far."""
        p = np.asarray(tracked_xy, dtype=float)
        lost = not bool(np.all(np.isfinite(p)))
        previous, self._previous = self._previous, None if lost else _Chain(p.copy(), travelled)
        tol = self.pose_jump_tolerance
        agrees = (not lost and previous is not None and previous.admits(p, travelled, tol)
                  and float(np.hypot(*(p - previous.xy))) >= 0.5 * (travelled - previous.travel))
        self._agreements = self._agreements + 1 if agrees else 0
        fits = not lost and self._anchor.admits(p, travelled, tol)
        jump = not lost and not fits
        self.reanchored = jump and self._agreements >= REANCHOR_AGREEMENTS
        if self.reanchored:
            jump = False
            self.reanchors += 1
        self._jumped.append(jump)
        if lost or jump:
            self.lost_poses += lost
            self.pose_jumps += jump
            self.consecutive_pose_losses += 1
            return None
        if fits:
            self._residual_sq += float(np.sum((p - self._anchor.predicted) ** 2))
            self._residual_n += 1
        self.last_xy = p.copy()
        self._anchor = _Chain(p.copy(), float(travelled))
        self.consecutive_pose_losses = 0
        return p

    def pose_spread(self) -> float:
        """σ̂ = √(Σ|r|² / 2n) [m], the per-axis RMS of the residuals r = p − (p_j + Σ δ) of
        the n accepted readings so far (re-anchors aside): the tracker's position noise, on
        the safe side (the anchor p_j is a noisy reading too, so r may hold two readings'
        noise). 0 until n reaches `window`: from the 3 start readings a 1 cm tracker gave
        1.9 cm (docs/decisions.md)."""
        n = self._residual_n
        return float(np.sqrt(self._residual_sq / (2 * n))) if n >= self.window else 0.0

    def note_echo(self, rejected: bool) -> None:
        """Whether a mapped measurement's first echo was rejected (echo gate, or the
        clearance disk it shows too long retracted)."""
        self._echo_rejected.append(rejected)
        self.consecutive_rejected_echoes = self.consecutive_rejected_echoes + 1 if rejected else 0

    def stop_reason(self) -> str:
        """"" while the run may go on, else why it must stop (class docstring)."""
        if self.consecutive_lost_records >= self.max_lost_records:
            return STOP_SIGNAL_LOST
        if self.consecutive_pose_losses >= self.max_pose_losses:
            return STOP_TRACKER_LOST
        if self.consecutive_rejected_echoes >= self.max_rejected_echoes:
            return STOP_INCONSISTENT
        for flags, share in ((self._echo_rejected, self.max_rejected_echo_share),
                             (self._jumped, self.max_pose_jump_share)):
            if len(flags) == self.window and sum(flags) > share * self.window:
                return STOP_INCONSISTENT
        return ""
