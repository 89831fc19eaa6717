"""Offline estimation of the propagation model from recorded echoes and tracked positions.

`calibrate` runs the four fits of `ugw_slam.estimation.propagation_fits` on the records of
a run and the tracked sensor positions (docs/results/propagation.md):

1. the transducer response H (centre, −6 dB bandwidth) from the mean power spectrum;
2. the distance scale k (true over model A0 group velocity) jointly with the plate lines,
   from the echoes sensed with the stated model and H;
3. the thickness d, the velocity scale v following from k: v(d)·C_g,A0(f_e·d) = k·c_g(f_e);
4. the attenuation α from the amplitudes of isolated first echoes;

then senses the records again with the estimated model; the distance scale refitted to them
is reported as a check (≈ 1), not fed back: with a model of a slightly wrong shape it jumps
as the detector's picks move by a lobe (docs/decisions.md). A parameter whose estimate lies
within 2 standard errors of the start value keeps the start value (`SIGNIFICANCE`). It
reports the A0 group velocity at the burst's centre frequency, c_g = v·C_g,A0(f_c·d), with
the standard error propagated from σ_k (statistical and the detector's systematic 0.25 %,
in quadrature) and σ_d (statistical and 1 % of the thickness) along the tie:
σ_c² = (c·σ_k/k)² + (∂c/∂d|_tied·σ_d)², and every parameter with its own.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import tomli_w
from numpy.typing import NDArray

from ugw_slam.core.config import Config
from ugw_slam.core.errors import SignalError
from ugw_slam.estimation.propagation_fits import (
    CalibrationError,
    ScaleFit,
    TransducerFit,
    blind_range,
    effective_frequency,
    fit_attenuation,
    fit_scale,
    fit_thickness,
    fit_transducer,
    focus_data,
    heard,
    initial_lines,
    tied_scale,
)
from ugw_slam.physics.dispersion import unit_curves
from ugw_slam.physics.material import Material
from ugw_slam.physics.propagation import PropagationParams, config_params
from ugw_slam.sensing.observation import EchoObservation
from ugw_slam.sensing.pipeline import SensingPipeline

__all__ = ["Calibration", "CalibrationError", "a0_group_velocity", "calibrate",
           "propagation_json", "stated_params", "with_params"]

FloatArray = NDArray[np.float64]

#: a parameter keeps its start (stated) value unless the estimate differs from it by more
#: than this many standard errors (the matched sample: k = 1.0036 ± 0.0028, which applied
#: moved its corners from 1.6 to 3.6 mm)
SIGNIFICANCE = 2.0
#: systematic error of the distance scale k, added in quadrature to its statistical one:
#: the detector's bias in matched simulations (tuning seeds 0-7: mean +0.26 % on the
#: sample's path, −0.11 % on the default lawn-mower)
SCALE_SYSTEMATIC = 0.0025
#: systematic error of the thickness, relative to the stated one, added likewise (matched
#: simulations, tuning seeds 0-2: +0.055 mm on the sample's path, up to +0.065 mm on the
#: default lawn-mower)
THICKNESS_SYSTEMATIC = 0.01


@dataclass(frozen=True)
class Calibration:
    """The estimated model, its standard errors, and what the fits saw."""

    params: PropagationParams
    sigmas: dict[str, float | None]
    a0_group_velocity: float       # at the burst's centre frequency [m/s]
    a0_group_velocity_sigma: float
    config: Config                 # the input configuration with [propagation] estimated
    observations: list[EchoObservation]   # the records sensed with the final model
    transducer: TransducerFit
    scale: ScaleFit                # the first distance-scale fit (stated model and H)
    final_scale: ScaleFit          # refitted to the records sensed with the estimate (k ≈ 1)
    thickness_curve: tuple[FloatArray, FloatArray]  # (thickness [m], J / max J)
    thickness_fit: float           # the focusing's maximiser [m] (before the kept test)
    passes: int                    # times the records were sensed
    kept: tuple[str, ...]          # parameters the data did not contradict: start value kept
    wall_time_s: float

    def toml(self) -> str:
        """The [propagation] table of the estimate (calibrate = false), for --config."""
        table = {k: v for k, v in dataclasses.asdict(self.config.propagation).items()
                 if v is not None}
        return ("# ugw calibrate: the estimated propagation model; combine with any config "
                "(--config)\n" + tomli_w.dumps({"propagation": table}))


def stated_params(config: Config) -> PropagationParams:
    """The model the file states: velocity scale 1, plate.thickness, flat H, no attenuation."""
    return PropagationParams(1.0, config.plate.thickness)


def with_params(config: Config, params: PropagationParams) -> Config:
    """`config` with [propagation] set to `params` (and calibrate off: it is the estimate)."""
    return config.replace(propagation=dataclasses.replace(
        config.propagation, velocity_scale=params.velocity_scale, thickness=params.thickness,
        transducer_center_shift=params.transducer_center_shift,
        transducer_bandwidth=params.transducer_bandwidth,
        attenuation_db_per_m=params.attenuation_db_per_m, calibrate=False))


def a0_group_velocity(config: Config, params: PropagationParams | None = None) -> float:
    """A0 group velocity [m/s] of the [propagation] model (or `params`) at
    signal.center_frequency: v·C_g,A0(f_c·d) (it does not depend on H or α)."""
    p = config_params(config) if params is None else params
    fc = config.signal.center_frequency
    curves = unit_curves(Material.from_config(config.material), fc * p.thickness)
    return float(curves.group_velocity("A0", fc, p.thickness, p.velocity_scale))


def calibrate(config: Config, signals: NDArray[np.floating[Any]], sensor_xy: FloatArray,
              rows: list[int] | None = None) -> Calibration:
    """Estimate the propagation model from records (N, n) at sensor positions (N, 2).

    Starts from the [propagation] model of `config` (module docstring); `rows` names the
    records in errors. Raises CalibrationError when the data do not determine the model and
    SignalError for a record that cannot be processed.
    """
    start = time.perf_counter()
    pipe0 = SensingPipeline.from_config(config)
    windowed = np.empty((len(signals), pipe0.n_samples))
    for k, z in enumerate(signals):
        try:
            windowed[k] = pipe0.prepare(z)
        except SignalError as exc:
            raise SignalError(f"measurement {k if rows is None else rows[k]}: {exc}") from None
    tr = fit_transducer(windowed, pipe0.model)
    params = dataclasses.replace(config_params(config), transducer_center_shift=tr.center_shift,
                                 transducer_bandwidth=tr.bandwidth)
    pipe = SensingPipeline.from_config(with_params(config, params))
    obs = pipe.process_batch(signals, rows=rows)
    blind = blind_range(config)
    first = fit_scale(sensor_xy, heard(obs), *initial_lines(sensor_xy, obs, config), blind)
    f_e = effective_frequency(pipe.model)
    target = first.scale * float(pipe.model.group_velocity("A0", f_e))
    focus = focus_data(pipe.model, windowed, first.distances(sensor_xy),
                       config.sensing.crosstalk_window_end, first.scale)
    thickness, s_t, v, curve, focus = fit_thickness(focus, target, f_e,
                                                    config.plate.thickness)
    s_t = float(np.hypot(s_t, THICKNESS_SYSTEMATIC * config.plate.thickness))
    thickness_fit = thickness
    alpha, s_alpha = fit_attenuation(focus, thickness, v)
    # keep what the data do not contradict (SIGNIFICANCE): the A0 group velocity at f_e
    # (k), the thickness (the shape of the curves), the attenuation
    material = pipe.model.material
    kept = []
    s_k = float(np.hypot(first.scale_sigma, SCALE_SYSTEMATIC))
    if abs(first.scale - 1.0) <= SIGNIFICANCE * s_k:
        kept.append("velocity")
    if abs(thickness - params.thickness) <= SIGNIFICANCE * s_t:
        kept.append("thickness")
    if s_alpha is None or alpha <= SIGNIFICANCE * s_alpha:
        kept.append("attenuation")
        alpha = params.attenuation_db_per_m
    held = float(pipe.model.group_velocity("A0", f_e))
    if "thickness" in kept:
        thickness = params.thickness
    if "velocity" in kept and "thickness" in kept:
        v = params.velocity_scale     # the start model's, exactly
    else:
        v = tied_scale(material, held if "velocity" in kept else target, f_e, thickness)
    new = dataclasses.replace(params, velocity_scale=v, thickness=thickness,
                              attenuation_db_per_m=alpha)
    fit, passes = first, 1
    # a loss the same at every frequency leaves the unit-norm dictionary as it is
    if dataclasses.replace(new, attenuation_db_per_m=params.attenuation_db_per_m) != params:
        # sense with the estimate; its distance scale is a check (≈ 1), not a correction
        obs = SensingPipeline.from_config(with_params(config, new)).process_batch(
            signals, rows=rows)
        passes = 2
        try:
            fit = fit_scale(sensor_xy, heard(obs), first.theta0, first.r, blind)
        except CalibrationError:    # a few records: the refit lost the lines
            fit = first
    params = new
    # standard errors (module docstring): k from the first fit, d from the focusing, each
    # with its systematic part
    rel_k = s_k / first.scale
    h = 1e-3 * thickness
    dv_dt = (tied_scale(material, target, f_e, thickness + h)
             - tied_scale(material, target, f_e, thickness - h)) / (2 * h)
    cg = a0_group_velocity(config, params)
    tied = [dataclasses.replace(params, thickness=t,
                                velocity_scale=params.velocity_scale
                                * tied_scale(material, target, f_e, t) / v)
            for t in (thickness - h, thickness + h)]
    dcg_dt = (a0_group_velocity(config, tied[1]) - a0_group_velocity(config, tied[0])) / (2 * h)
    sigmas = {"velocity_scale": float(np.hypot(params.velocity_scale * rel_k, dv_dt * s_t)),
              "thickness": s_t, "transducer_center_shift": tr.center_shift_sigma,
              "transducer_bandwidth": tr.bandwidth_sigma, "attenuation_db_per_m": s_alpha}
    return Calibration(params, sigmas, cg, float(np.hypot(cg * rel_k, dcg_dt * s_t)),
                       with_params(config, params), obs, tr, first, fit, curve,
                       thickness_fit, passes, tuple(kept), time.perf_counter() - start)


def propagation_json(config: Config, calibration: Calibration | None,
                     skipped_because: str | None = None) -> dict[str, Any]:
    """The `propagation` object of result.json (docs/result-format.md): the model used, with
    standard errors when it was estimated."""
    stated = stated_params(config)
    c = calibration
    params = config_params(config) if c is None else c.params
    sig: dict[str, float | None] = {} if c is None else c.sigmas
    return {
        "calibrated": c is not None, "skipped_because": skipped_because,
        "center_frequency_hz": config.signal.center_frequency,
        "a0_group_velocity_m_s": (a0_group_velocity(config, params) if c is None
                                  else c.a0_group_velocity),
        "a0_group_velocity_sigma_m_s": None if c is None else c.a0_group_velocity_sigma,
        "stated_a0_group_velocity_m_s": a0_group_velocity(config, stated),
        "velocity_scale": params.velocity_scale,
        "velocity_scale_sigma": sig.get("velocity_scale"),
        "thickness_m": params.thickness, "thickness_sigma_m": sig.get("thickness"),
        "stated_thickness_m": stated.thickness,
        "transducer_center_shift": params.transducer_center_shift,
        "transducer_center_shift_sigma": sig.get("transducer_center_shift"),
        "transducer_bandwidth": params.transducer_bandwidth,
        "transducer_bandwidth_sigma": sig.get("transducer_bandwidth"),
        "attenuation_db_per_m": params.attenuation_db_per_m,
        "attenuation_sigma_db_per_m": sig.get("attenuation_db_per_m"),
        "distance_scale": None if c is None else c.scale.scale,
        "distance_scale_sigma": None if c is None else c.scale.scale_sigma,
        "final_distance_scale": None if c is None else c.final_scale.scale,
        "echoes_used": None if c is None else len(c.scale.measured),
        "echo_residual_rms_m": None if c is None else c.final_scale.residual_rms,
        "passes": None if c is None else c.passes,
        "kept": None if c is None else list(c.kept),
        "wall_time_s": None if c is None else c.wall_time_s,
    }
