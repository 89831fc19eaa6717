"""One exploration in simulation: the simulated world's parts wired into the engine.

`build` makes the world and every part from the configuration: the sensor (pulse-echo
simulator + sensing pipeline, with propagation.online the `OnlinePropagation` estimate), the
localizer (the simulated tracker, or a SLAM session on drifting wheel odometry for
backend.kind ≠ ground-truth), the gated maps, the frontier planner with its strategy
(``prior`` gets the world's plate as its prior map), the mover and the safeguard. `wrap` may
replace the raw parts first (fault injection). `run_exploration` runs it and joins the
engine's log with the world's truth into an `ExplorationResult`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from explorer.engine.explorer import Explorer, LoopState, RunLog
from explorer.engine.localizers import SlamLocalizer, Tracker, TrackerLocalizer
from explorer.engine.parts import Localizer
from explorer.engine.progress import CoverageBar
from explorer.engine.result import STOP_INTERRUPTED, ExplorationResult, exploration_result
from explorer.engine.safeguard import Safeguard
from explorer.planning.planner import FrontierPlanner, safety_margin
from explorer.planning.strategies import Strategy, make_strategy
from explorer.sim.world import (
    SimulatedMover,
    SimulatedOdometry,
    SimulatedSensor,
    SimulatedWorld,
)
from ugw_slam.core.config import Config
from ugw_slam.estimation.online import NEEDS_TRACKER, OnlinePropagation, online_pipeline
from ugw_slam.estimation.session import SlamSession
from ugw_slam.evaluation.trajectory import slam_errors
from ugw_slam.mapping.gated import GatedMaps

#: the backend's odometry heading std per step is this many times the simulated one for
#: backends without a bias model (EKF, factor graph with backend.odometry_bias false)
#: (docs/decisions.md, "simulated run")
ODOMETRY_INFLATION = 10.0


@dataclass
class RawParts:
    """The parts fault injection may wrap: the pipeline, the record at a true sensor
    position, and the tracker."""

    pipeline: object
    record: Callable[[np.ndarray], np.ndarray]
    tracker: Tracker


@dataclass
class SimulatedRun:
    """The world and the wired engine of one simulated exploration."""

    world: SimulatedWorld
    explorer: Explorer
    maps: GatedMaps
    planner: FrontierPlanner
    localizer: Localizer
    session: SlamSession | None
    propagation: OnlinePropagation | None = None


def slam_config(config: Config, world: SimulatedWorld) -> Config:
    """The configuration the pose backend works with: the robot's own sensor offset and,
    without a bias model, the inflated heading noise (ODOMETRY_INFLATION)."""
    ox, oy = world.robot.sensor_offset
    b = config.backend
    biased = b.kind == "factor-graph" and b.odometry_bias
    inflation = 1.0 if biased else ODOMETRY_INFLATION
    return config.replace(**{
        "robot.sensor_offset_x": float(ox), "robot.sensor_offset_y": float(oy),
        "backend.odometry_rotation_noise_deg_per_m":
            inflation * b.odometry_rotation_noise_deg_per_m})


def build(config: Config, *, observer: Callable[[LoopState], None] | None = None,
          strategy: Strategy | None = None,
          wrap: Callable[[RawParts, SimulatedWorld], RawParts] | None = None) -> SimulatedRun:
    """World and engine of one run (module docstring)."""
    world = SimulatedWorld(config)
    pipeline, online = online_pipeline(config, config.backend.kind == "ground-truth")
    raw = RawParts(pipeline, world.record, world.tracker())
    if wrap is not None:
        raw = wrap(raw, world)
    sensor = SimulatedSensor(world, raw.pipeline, raw.record)
    maps = GatedMaps(config, world.spec)
    safeguard = Safeguard.from_config(config.explorer, world.robot.sensor_xy)
    session = None
    if config.backend.kind == "ground-truth":
        localizer: Localizer = TrackerLocalizer(raw.tracker, safeguard, world.robot.sensor_xy)
        mover = SimulatedMover(world)
    else:
        odometry = SimulatedOdometry(world)
        session = SlamSession(slam_config(config, world), world.robot.pose, maps)
        localizer = SlamLocalizer(session, odometry, maps.mapper, config.backend.further_echoes,
                                  raw.tracker, config.backend.tracker_fix_every)
        mover = SimulatedMover(world, localizer, odometry)
    if strategy is None:
        prior = world.prior_map() if config.explorer.strategy == "prior" else None
        strategy = make_strategy(config.explorer.strategy, config, prior=prior)
    planner = FrontierPlanner(maps, strategy, config.explorer, safety_margin(config),
                              world.plan_rng)

    def observe(state: LoopState) -> None:
        world.observe(state)
        if observer is not None:
            observer(state)

    engine = Explorer(config.explorer, sensor=sensor, localizer=localizer, maps=maps,
                      planner=planner, mover=mover, safeguard=safeguard, observer=observe,
                      propagation=online)
    return SimulatedRun(world, engine, maps, planner, localizer, session, online)


def result_of(run: SimulatedRun, log: RunLog) -> ExplorationResult:
    """The engine's log and the world's truth as one `ExplorationResult`."""
    world = run.world
    result = exploration_result(world.config, log, run.maps, run.planner, world)
    if run.propagation is not None:
        result.propagation = run.propagation.report()
    elif run.session is not None and run.session.echo_scale() is not None:
        result.propagation = run.session.echo_scale_report()
    elif world.config.propagation.online:
        result.propagation = {"online": {"skipped_because": NEEDS_TRACKER}}
    if run.session is not None:
        poses = run.session.poses()
        true = np.array(world.true_poses).reshape(-1, 3)
        if log.stopped_because == STOP_INTERRUPTED:   # a pose may lack its estimate
            n = min(len(poses), len(true))
            poses, true = poses[:n], true[:n]
        result = replace(result, trajectory_estimate=poses.tolist(),
                         trajectory_true=true.tolist(), rebuilds=run.session.rebuilds,
                         reseeds=run.session.reseeds,
                         tracker_fixes=(run.localizer.fixes
                                        if isinstance(run.localizer, SlamLocalizer) else 0))
        if len(poses) >= 2:
            result.slam = slam_errors(poses, true, result.plate_estimate, world.plate)
    return result


def run_exploration(config: Config, *, progress: bool = False,
                    observer: Callable[[LoopState], None] | None = None,
                    strategy: Strategy | None = None,
                    wrap: Callable[[RawParts, SimulatedWorld], RawParts] | None = None,
                    interruptible: bool = False) -> ExplorationResult:
    """One autonomous exploration of the simulated plate (Algorithm 2 inside sec. 3.1.5).

    `observer` is called after every measurement with the `LoopState` (for figures);
    `strategy` overrides explorer.strategy (to try a new one); `wrap` replaces raw parts.
    `interruptible`: Ctrl-C ends the run with stopped_because "interrupted" and returns what
    was done (the robot is stopped first); otherwise KeyboardInterrupt propagates.
    """
    def watch(state: LoopState) -> None:
        bar.update(state.coverage or 0.0, state.distance, state.step)
        if observer is not None:
            observer(state)

    run = build(config, observer=watch, strategy=strategy, wrap=wrap)   # refuses bad set-ups
    bar = CoverageBar("coverage", config.explorer.max_distance, enabled=progress)
    try:
        log = run.explorer.run()
    except KeyboardInterrupt:
        if not interruptible:
            raise
        log = run.explorer.log
        log.stopped_because = STOP_INTERRUPTED
        run.localizer.finish()
    finally:
        bar.close()
    return result_of(run, log)
