"""The exploration engine (thesis sec. 3.1.5–3.1.7, Algorithm 2): it wires injected parts.

One measurement: the sensor acquires a record, the safeguard has it sensed, the localizer
says where it was taken, the maps take it through the echo gate, the localizer keeps the
maps on its belief, and the observer sees the state. Between measurements the planner
re-checks the goal and the mover drives the sensor Δ = explorer.measure_step along the
safe path; the safeguard hears every drive command (its prediction of the sensor), and the
planner's margin widens with the tracker's position spread the safeguard measures. With an
online propagation estimate (`OnlinePropagation`), each mapped record is kept for it, and a
revision at a checkpoint, or a bound that leaves no valid frontier and is widened
(`_relax`), has the maps hear the records again. The run
stops when no valid frontier is left, at explorer.max_distance (MIN_MOTION says when it is
reached), when the safeguard or a part says so, or when an acquisition still fails after
ACQUISITION_RETRIES.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from explorer.engine.parts import Localizer, Mover, RunStopped, Sensor
from explorer.engine.safeguard import Safeguard
from explorer.planning.frontiers import Frontiers
from explorer.planning.planner import STOP_NO_VALID, FrontierPlanner, Plan
from explorer.planning.strategies import replan_distance
from ugw_slam.core.config import ExplorerConfig
from ugw_slam.core.errors import HardwareError
from ugw_slam.core.geometry import Plate
from ugw_slam.estimation.online import OnlinePropagation
from ugw_slam.mapping.gated import GatedMaps
from ugw_slam.mapping.grid import GridSpec
from ugw_slam.mapping.mapper import PlateMapper
from ugw_slam.sensing.observation import EchoObservation

FloatArray = NDArray[np.float64]

STOP_MAX_DISTANCE = "max_distance"
STOP_ACQUISITION = "acquisition_fault"
#: a failed acquisition (HardwareError) is tried again this many times before the run stops
ACQUISITION_RETRIES = 3
#: the least sensor travel [m] the loop asks of the mover: a shorter motion counts as none,
#: and the run is at explorer.max_distance once less than this is left of it, or once the
#: mover makes no motion on a step the cap cut short
MIN_MOTION = 1e-6
#: measurements taken again in place, before a stop for want of a valid frontier, when an
#: echo was rejected since the last plan (docs/decisions.md, "engine")
RECHECKS = 3


@dataclass
class LoopState:
    """What an observer may read after each measurement; do not mutate. The engine fills
    the beliefs (`believed` is the believed sensor path, `heading` the believed robot yaw,
    `record` and `observation` the last raw record and what sensing made of it, None for a
    refused record; `replans` counts the plans so far); the simulated world adds its truth
    (`plate_true`, `coverage`, and `trajectory` as the true sensor path) before its own
    observers see the state."""

    spec: GridSpec
    mapper: PlateMapper
    step: int = 0
    distance: float = 0.0
    believed: list[list[float]] = field(default_factory=list)
    heading: float = 0.0
    record: FloatArray | None = None
    observation: EchoObservation | None = None
    replans: int = 0
    plate_estimate: Plate | None = None
    goal: FloatArray | None = None
    waypoints: list[FloatArray] = field(default_factory=list)
    trajectory: list[list[float]] = field(default_factory=list)
    frontiers: Frontiers | None = None
    set_aside: NDArray[np.bool_] | None = None
    plate_true: Plate | None = None
    coverage: float | None = None


@dataclass
class RunLog:
    """The engine's record of a run, one entry per measurement."""

    distance_m: list[float] = field(default_factory=list)
    echo_m: list[float | None] = field(default_factory=list)
    sensor_xy: list[list[float]] = field(default_factory=list)   # believed
    stopped_because: str = ""
    stop_detail: str = ""
    acquisition_faults: list[str] = field(default_factory=list)


class Explorer:
    """One exploration from injected parts; `run` once."""

    def __init__(self, explorer: ExplorerConfig, *, sensor: Sensor, localizer: Localizer,
                 maps: GatedMaps, planner: FrontierPlanner, mover: Mover,
                 safeguard: Safeguard, observer: Callable[[LoopState], None] | None = None,
                 propagation: OnlinePropagation | None = None) -> None:
        self.ex = explorer
        self.sensor, self.localizer, self.maps = sensor, localizer, maps
        self.planner, self.mover, self.safeguard = planner, mover, safeguard
        self.observer = observer
        self.propagation = propagation
        if propagation is not None:
            maps.bound_scale = propagation.bound_scale
        self.state = LoopState(maps.spec, maps.mapper, set_aside=planner.set_aside.cells)
        self.travelled = 0.0
        self.log = RunLog()

    # -- one measurement ------------------------------------------------------------------
    def measure(self) -> str:
        """One measurement where the sensor stands; "" on success, else the stop reason."""
        try:
            signal = self._acquire()
        except RunStopped as stop:
            self.log.stop_detail = stop.detail
            return stop.reason
        if signal is None:
            return STOP_ACQUISITION
        obs = self.safeguard.observe(self.sensor, signal)   # None: a refused record (lost)
        fix = self.localizer.locate(obs, self.travelled)
        if fix.stop:
            return fix.stop
        if obs is not None and fix.mappable:
            verdict = self.maps.add(fix.sensor_xy, obs, fix.pose_index)
            if self.propagation is not None:
                self.propagation.mapped(signal)
            if verdict is not None:
                self.safeguard.note_echo(verdict.dropped or verdict.retracted > 0)
        stop = self.safeguard.stop_reason()
        if stop:
            return stop
        self.localizer.follow()
        self._revise()
        xy = self.localizer.sensor_xy
        self.log.distance_m.append(self.travelled)
        self.log.echo_m.append(None if obs is None or obs.first_echo is None
                               else float(obs.first_echo))
        self.log.sensor_xy.append([float(xy[0]), float(xy[1])])
        st = self.state
        st.spec, st.set_aside = self.maps.spec, self.planner.set_aside.cells   # maybe grown
        st.step, st.distance = len(self.log.distance_m), self.travelled
        st.trajectory = st.believed = self.log.sensor_xy
        st.heading = self.localizer.heading()
        st.record, st.observation, st.replans = signal, obs, self.planner.replans
        if self.observer is not None:
            self.observer(st)
        return ""

    def _revise(self) -> None:
        """At a checkpoint of the online propagation estimate: the maps hear the records
        again (sensed with the new model, or with the clearance bound's new scale)."""
        online = self.propagation
        if online is None or self.maps.holding or not online.due():
            return
        revision = online.revise(self.maps.mapper.positions)
        if revision is None:
            return
        heard = revision.observations
        self.maps.reheard(self.maps.received if heard is None else heard, online.bound_scale)

    def _relax(self) -> bool:
        """No valid frontier under the online estimate's conservative bound: the bound
        widens (`OnlinePropagation.relax`, or the SLAM session's with the factor graph's
        distance scale) and the maps hear the records again under it; True when it did (the
        planner tries again)."""
        online = self.propagation
        if online is None:
            return self.localizer.widen_bound()
        if not online.relax(self.maps.mapper.positions):
            return False
        self.maps.reheard(self.maps.received, online.bound_scale)
        return True

    def _acquire(self) -> FloatArray | None:
        """A record, retried up to ACQUISITION_RETRIES times on HardwareError (a DAQ timeout
        or fault); None when every attempt failed."""
        for attempt in range(ACQUISITION_RETRIES + 1):
            try:
                return self.sensor.acquire()
            except HardwareError as exc:
                self.log.acquisition_faults.append(f"attempt {attempt + 1}: {exc}")
        return None

    def _start(self) -> str:
        """The start measurements, mapped together once all were taken (`GatedMaps.release`),
        then, while nothing is in-plate yet, more in place."""
        self.maps.hold()
        stopped = self.measure()
        for _ in range(self.ex.bootstrap_measurements - 1):
            if stopped:
                break
            stopped = self.measure()
        for verdict in self.maps.release():
            self.safeguard.note_echo(verdict.dropped or verdict.retracted > 0)
        if not stopped:
            stopped = self.safeguard.stop_reason()
        for _ in range(self.ex.bootstrap_measurements):
            if stopped or self.maps.mapper.in_plate.any():
                break
            stopped = self.measure()
        return stopped

    # -- the run --------------------------------------------------------------------------
    def run(self) -> RunLog:
        """Explore until a stop reason (module docstring); the robot is stopped at the end."""
        try:
            self.log.stopped_because = self._explore()
        except RunStopped as stop:
            self.log.stopped_because, self.log.stop_detail = stop.reason, stop.detail
        finally:
            self.mover.stop()
        self.localizer.finish()
        return self.log

    def _explore(self) -> str:
        ex, planner = self.ex, self.planner
        stopped = self._start()
        need_plan, goal, waypoints, since_plan = True, None, [], 0.0
        timed, before = False, None   # replanning only for s_exp; the goal before this one
        rechecks, planned = 0, 0      # measurements in place; rejected echoes at the last plan
        while not stopped:
            if self.travelled > ex.max_distance - MIN_MOTION:
                return STOP_MAX_DISTANCE
            if need_plan:
                plan = self._replan()
                if plan == STOP_NO_VALID and rechecks < RECHECKS and self.maps.rejected > planned:
                    rechecks += 1
                    stopped = self.measure()
                    continue
                if plan == STOP_NO_VALID and self._relax():
                    continue
                if isinstance(plan, str):
                    return plan
                rechecks, planned = 0, self.maps.rejected
                since_plan, need_plan = 0.0, False
                if timed and self._flips_back(plan.goal, before):
                    timed = False  # keep going to the current goal (see _flips_back)
                else:
                    before, goal = goal, plan.goal
                    waypoints = list(plan.path.waypoints[1:])
                    self.state.goal, self.state.waypoints = goal, waypoints
            step = min(ex.measure_step, ex.max_distance - self.travelled)
            moved = self._advance(waypoints, step)
            if moved < MIN_MOTION:
                if step < ex.measure_step:   # the rest of the cap is below what the mover
                    return STOP_MAX_DISTANCE  # drives (a unicycle stops 0.1 mm short)
                planner.mark_goal(goal, self.localizer.sensor_xy)
                need_plan = True
                continue
            self.travelled += moved
            since_plan += moved
            stopped = self.measure()
            if stopped:
                break
            need_plan, timed = self._recheck(goal, waypoints, since_plan)
        return stopped

    def _replan(self) -> Plan | str:
        self.planner.widen(self.safeguard.pose_spread())
        plan = self.planner.replan(self.localizer.sensor_xy, self.localizer.heading())
        self.state.plate_estimate = self.planner.plate_estimate
        self.state.frontiers = self.planner.frontiers
        return plan

    def _recheck(self, goal: FloatArray, waypoints: list[FloatArray],
                 since_plan: float) -> tuple[bool, bool]:
        """Repetitive re-checking after a measurement: replan when the goal is reached or no
        longer valid, when the rest of the path has left the safe region, or (multi-step
        strategies) after s_exp of travel. Returns (replan, timed replan)."""
        planner, xy = self.planner, self.localizer.sensor_xy
        planner.widen(self.safeguard.pose_spread())
        valid = planner.goal_is_valid(goal)
        planner.set_aside_near(xy)
        if not waypoints and planner.stops_short(goal, xy):
            planner.mark_goal(goal, xy)   # at the end of a path that stops short of it
        clear = planner.path_clear(xy, waypoints)
        must = not waypoints or not valid or not clear
        strategy = planner.strategy
        timed = (not must and strategy.multi_step
                 and since_plan >= replan_distance(strategy, self.ex.s_exp) - 1e-9)
        return must or timed, timed

    def _advance(self, waypoints: list[FloatArray], step: float) -> float:
        """Drive the sensor up to `step` along the waypoints, each command told to the
        safeguard; returns the travelled length."""
        moved = 0.0
        while waypoints and step - moved >= MIN_MOTION:
            travelled, reached = self.mover.drive_towards(waypoints[0], step - moved)
            self.safeguard.drove(waypoints[0], travelled)
            moved += travelled
            if reached:
                waypoints.pop(0)
            elif travelled < 1e-9:
                break
        return moved

    def _flips_back(self, new_goal: FloatArray, before: FloatArray | None) -> bool:
        """A timed replan that picks the goal abandoned at the previous replan while the
        current one is still valid and reachable: the utility flip-flops between two goals,
        so the engine keeps the current goal until it is reached or becomes invalid."""
        return (before is not None
                and float(np.hypot(*(new_goal - before))) < 2 * self.maps.spec.cell)
