"""The four fits behind the propagation-model estimate (`ugw_slam.estimation.calibration`).

The records z_i and the sensor positions p_i of a run (tracker poses) give, each with a
standard error (docs/results/propagation.md):

1. **Transducer** (`fit_transducer`): the mean power spectrum of the windowed records is
   P(f) = A·|S(f)|²·|H(f)|² + N (S the burst, H the pulse-echo response of
   `ugw_slam.physics.propagation`, N white noise); log P is fitted by robust least squares
   with |H|² = exp(−λ(f − f_t)²), λ = 8 ln 2 / (B·f_t)². H is flat (B = None) when
   λ < 3 σ_λ.
2. **Distance scale** (`fit_scale`): an echo from true distance d, heard through a model
   whose velocities are 1/k of the true ones, is measured at d' = d / k. With the tracked
   positions, the true distance to edge a is r_a − n_a·p_i, so (θ0, r_0..3, k) minimise
   Σ ρ(d'_i − (r_a(i) − n(θ0 + a(i)·π/2)·p_i) / k) (soft-L1 ρ, a(i) the edge whose
   prediction is nearest, re-associated). A constant offset of every echo is absorbed by the
   r_a; only the rate at which d' follows the sensor's motion towards the edge sets k. Its
   standard error is (JᵀJ)⁻¹ scaled by the residuals' robust spread (1.4826·MAD).
3. **Thickness** (`fit_thickness`): with the geometry of step 2 fixed, the model echoes of
   each mode m at every edge distance d_ie are correlated with the record,
   J(d) = Σ_i Σ_e Σ_m |Σ_f Z_i*(f) S H e^{−2i k_m(f) d_ie}| / (‖Z_i‖·‖S H‖) (the focusing
   of Ouabi et al., Ultrasonics 2022, at known geometry), and d maximises J with the
   velocity scale tied to the measured A0 group velocity at the effective frequency f_e
   (the centroid of |S H|²): v(d)·C_g,A0(f_e·d) = k·c_g,model(f_e). S0 is nearly
   non-dispersive, so its delay against A0 fixes d; an S0 echo counts only clear of the
   other first-order echoes (`ECHO_CLEARANCE`), placed with the thickness the A0 terms
   alone give first; the A0 chirp counts everywhere. σ_d is the
   M-estimator sandwich √(Σ_b (Σ_{i∈b} J_i′)²) / |Σ_i J_i″| over blocks b of consecutive
   records (cluster-robust: neighbours share their interference).
4. **Attenuation** (`fit_attenuation`): the A0 amplitude of a first echo clear of the other
   first-order echoes (`ECHO_CLEARANCE`),
   a_i = √(2 d_i)·|Σ_f Z_i* S H e^{−2i k(f) d_i}| / Σ_f |S H|², follows
   ln a_i = ln R − 2 α d_i (α in Np/m); robust least squares.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.fft import rfft, rfftfreq
from scipy.optimize import least_squares, minimize_scalar

from ugw_slam.core.config import Config
from ugw_slam.core.errors import UgwError
from ugw_slam.estimation.echo_model import rectangle_plate
from ugw_slam.mapping.beamforming import BeamformingMap
from ugw_slam.mapping.rectangle import estimate_rectangle
from ugw_slam.physics.dispersion import unit_curves
from ugw_slam.physics.material import Material
from ugw_slam.physics.propagation import NEPER_PER_DB, PropagationModel
from ugw_slam.sensing.observation import EchoObservation

FloatArray = NDArray[np.float64]

#: records and angle step [deg] of the beamforming map that starts the distance-scale fit
INIT_RECORDS, INIT_THETA_STEP_DEG = 80, 2.0
#: fewest first echoes the distance-scale fit needs
MIN_ECHOES = 12
#: echoes nearer than the blind range (the crosstalk window) plus this are not fitted [m]
BLIND_SLACK = 0.02
#: soft-L1 scale of the distance-scale fit [m]
ECHO_SCALE = 0.005
#: thickness search range, relative to the stated thickness
THICKNESS_RANGE = (0.6, 1.5)
#: records used by the focusing objective (evenly spaced)
FOCUS_RECORDS = 120
#: an S0 echo enters the focusing, and a first echo's amplitude the attenuation, only this
#: far in time from every other first-order echo [s] (tuned on seeds 0-2: overlapping A0
#: echoes biased the thickness of narrow-band transducers by 0.5 mm, and 60 µs left too few
#: amplitudes on the default lawn-mower path)
ECHO_CLEARANCE = 30e-6
#: consecutive focusing records whose scores are summed in the thickness's standard error
FOCUS_BLOCK = 10
#: frequency bins used by the focusing objective: |S H| above this share of its peak
FOCUS_BAND = 0.05


class CalibrationError(UgwError):
    """The recording does not determine the propagation model (too few echoes, no motion)."""


@dataclass(frozen=True)
class TransducerFit:
    """Step 1: centre shift and −6 dB bandwidth (None: flat), with standard errors."""

    center_shift: float
    center_shift_sigma: float | None
    bandwidth: float | None
    bandwidth_sigma: float | None
    frequency: FloatArray          # [Hz] fitted bins
    power: FloatArray              # mean record power P(f), normalised to its peak
    fitted: FloatArray             # the fitted A·|S|²·|H|² + N on the same bins
    response: FloatArray           # the fitted |H(f)|² (1 when flat)


@dataclass(frozen=True)
class ScaleFit:
    """Step 2: the distance scale k = true/model velocity and the fitted plate lines."""

    scale: float
    scale_sigma: float
    theta0: float
    r: FloatArray                  # (4,) offsets of the lines θ0 + kπ/2 [m]
    position: NDArray[np.intp]     # position index of each fitted echo
    edge: NDArray[np.intp]         # edge each fitted echo was associated with
    measured: FloatArray           # d' of the fitted echoes [m]
    predicted: FloatArray          # (r_a − n_a·p)/k at the solution [m]
    residual_rms: float            # [m], inliers (|residual| < 3·ECHO_SCALE)

    def distances(self, sensor_xy: FloatArray) -> FloatArray:
        """(N, 4) true distances r_e − n_e·p of each position to each fitted line [m]."""
        th = self.theta0 + np.arange(4) * (np.pi / 2)
        return self.r[None, :] - sensor_xy @ np.stack([np.cos(th), np.sin(th)])


def blind_range(config: Config) -> float:
    """Distance below which the crosstalk window removes the A0 echo, plus BLIND_SLACK [m]."""
    model = PropagationModel.from_config(config)
    cg = float(model.group_velocity("A0", config.signal.center_frequency))
    return 0.5 * cg * config.sensing.crosstalk_window_end + BLIND_SLACK


# -- step 1 ---------------------------------------------------------------------------------
#: the widest bandwidth and largest centre shift [propagation] admits (transducer_bandwidth,
#: transducer_center_shift)
MAX_BANDWIDTH, MAX_CENTER_SHIFT = 5.0, 0.5


def fit_transducer(windowed: FloatArray, model: PropagationModel) -> TransducerFit:
    """Transducer centre and bandwidth from the mean power spectrum (module docstring, 1)."""
    fs, n_fft = model.sampling_rate, model.n_fft
    power = np.mean(np.abs(rfft(windowed, n_fft, axis=-1)) ** 2, axis=0)
    s2 = np.abs(rfft(model.excitation, n_fft)) ** 2
    f = rfftfreq(n_fft, 1.0 / fs)
    sel = (s2 > 1e-4 * s2.max()) & (f > 0.0) & (power > 0.0)
    fc = float(model.center_frequency or 1.0)
    x, s, p = f[sel] / fc, s2[sel] / s2.max(), power[sel] / power[sel].max()

    def model_power(q: FloatArray) -> FloatArray:
        return np.exp(q[0]) * s * np.exp(-q[2] * (x - q[1]) ** 2) + np.exp(q[3])

    sol = least_squares(lambda q: np.log(model_power(q)) - np.log(p),
                        [0.0, 1.0, 0.0, np.log(1e-4)], loss="soft_l1", f_scale=0.5,
                        bounds=([-30.0, 0.3, 0.0, -60.0], [30.0, 3.0, 200.0, 10.0]))
    cov = _covariance(sol)
    lam, c = float(sol.x[2]), float(sol.x[1])
    s_lam, s_c = float(np.sqrt(cov[2, 2])), float(np.sqrt(cov[1, 1]))
    fitted = model_power(sol.x)
    b = float(np.sqrt(8.0 * np.log(2.0) / lam) / c) if lam > 0.0 else np.inf
    # a response not resolved, or wider or farther off than [propagation] admits, is flat
    # within the burst's band
    if lam < 3.0 * s_lam or not (b <= MAX_BANDWIDTH and abs(c - 1.0) <= MAX_CENTER_SHIFT):
        return TransducerFit(0.0, None, None, None, f[sel], p, fitted, np.ones_like(x))
    # B = √(8 ln 2 / λ) / c: relative errors add in quadrature (delta method)
    s_b = b * float(np.hypot(0.5 * s_lam / lam, s_c / c))
    return TransducerFit(c - 1.0, s_c, b, s_b, f[sel], p, fitted, np.exp(-lam * (x - c) ** 2))


def _covariance(sol: object, robust_scale: bool = False) -> FloatArray:
    """(JᵀJ)⁻¹·s² of a scipy least_squares solution, s² = 2·cost/(m − n) or, with
    `robust_scale`, (1.4826·MAD of the residuals)² (outliers inflate the robust cost);
    +inf on the diagonal when the problem is degenerate (JᵀJ with unit-norm columns has a
    condition number above 1e10)."""
    jac = sol.jac  # type: ignore[attr-defined]
    m, n = jac.shape
    if robust_scale:
        res = sol.fun  # type: ignore[attr-defined]
        s2 = (1.4826 * float(np.median(np.abs(res - np.median(res))))) ** 2
    else:
        s2 = 2.0 * float(sol.cost) / max(m - n, 1)  # type: ignore[attr-defined]
    norm = np.linalg.norm(jac, axis=0)
    if not np.all(np.isfinite(jac)) or np.any(norm == 0.0):
        return np.full((n, n), np.inf)
    jn = jac / norm
    if np.linalg.cond(jn.T @ jn) > 1e10:
        return np.full((n, n), np.inf)
    return np.linalg.inv(jn.T @ jn) / np.outer(norm, norm) * s2


# -- step 2 ---------------------------------------------------------------------------------
def initial_lines(sensor_xy: FloatArray, observations: list[EchoObservation],
                  config: Config) -> tuple[float, FloatArray]:
    """(θ0, r) of the beamforming rectangle (eq. 3.5, no grid mask) of `INIT_RECORDS` evenly
    spaced records on a coarse map: the start of the distance-scale fit, whose association
    only needs each edge within a few centimetres."""
    lo, hi = sensor_xy.min(axis=0), sensor_xy.max(axis=0)
    r_max = config.sensing.r_max
    bmap = BeamformingMap(0.5 * (lo + hi), 0.5 * float(np.hypot(*(hi - lo))) + r_max,
                          theta_step=np.deg2rad(INIT_THETA_STEP_DEG),
                          r_step=config.mapping.r_step, max_range=r_max)
    pick = np.unique(np.linspace(0, len(sensor_xy) - 1, min(INIT_RECORDS, len(sensor_xy)))
                     .round().astype(int))
    for i in pick:
        bmap.add(sensor_xy[i], observations[i].r_grid, observations[i].envelope)
    est = estimate_rectangle(bmap, (sensor_xy @ bmap.normals.T).max(axis=0))
    if est is None:
        raise CalibrationError("no plate lines in the beamforming map")
    return est.theta0, np.asarray(est.r, dtype=float)


def heard(observations: list[EchoObservation]) -> list[tuple[float, ...]]:
    """The first and the next echo of each observation (those the backends hear too)."""
    return [() if o.first_echo is None else (o.first_echo, *o.further_echoes[:1])
            for o in observations]


def fit_scale(sensor_xy: FloatArray, echoes: list[tuple[float, ...]], theta0: float,
              r: FloatArray, min_echo: float, scale: float = 1.0) -> ScaleFit:
    """Joint robust fit of k and the rectangle lines to the echoes heard at each position
    (first and next; module docstring, 2)."""
    index = np.array([i for i, e in enumerate(echoes) for _ in e], dtype=np.intp)
    d = np.array([x for e in echoes for x in e], dtype=float)
    use = np.isfinite(d) & (d >= min_echo)
    if int(use.sum()) < MIN_ECHOES:
        raise CalibrationError(f"only {int(use.sum())} echoes beyond {min_echo:.2f} m "
                               f"(need {MIN_ECHOES})")
    p, dm = sensor_xy[index[use]], d[use]
    q = np.concatenate([[theta0], r, [scale]])

    def predicted(q: FloatArray) -> FloatArray:
        th = q[0] + np.arange(4) * (np.pi / 2)
        return (q[1:5][None, :] - p @ np.stack([np.cos(th), np.sin(th)])) / q[5]

    def corner_distances(q: FloatArray) -> FloatArray:
        corners = rectangle_plate(q[:5]).corners
        return np.hypot(*(p[:, None, :] - corners[None]).transpose(2, 0, 1)) / q[5]

    for _ in range(3):
        lines = predicted(q)
        edge = np.argmin(np.abs(lines - dm[:, None]), axis=1)
        # an echo nearer a corner's distance than its line's is the corner (its distance
        # follows the motion more slowly: it would bias k upwards); it is left out
        rows = np.flatnonzero(np.abs(lines[np.arange(len(dm)), edge] - dm)
                              <= np.abs(corner_distances(q) - dm[:, None]).min(axis=1))
        edge = edge[rows]
        # only the lines some echo is associated with are free (a short path may hear two)
        free = np.concatenate([[0], 1 + np.unique(edge), [5]])

        def residual(x: FloatArray, edge: NDArray = edge, free: NDArray = free,
                     q: FloatArray = q, rows: NDArray = rows) -> FloatArray:
            full = q.copy()
            full[free] = x
            return dm[rows] - predicted(full)[rows, edge]

        sol = least_squares(residual, q[free], loss="soft_l1", f_scale=ECHO_SCALE,
                            x_scale="jac")
        q = q.copy()
        q[free] = sol.x
    cov = _covariance(sol, robust_scale=True)
    # the scale is identified by how the echoes follow the motion: with too little of it
    # (a path parallel to every edge) the fit is degenerate
    sigma = float(np.sqrt(cov[-1, -1]))
    if not (np.isfinite(sigma) and sigma < 0.02 and 0.5 < q[5] < 2.0):
        raise CalibrationError(f"the path does not determine the distance scale "
                               f"(k = {q[5]:.3f} ± {sigma:.3f})")
    res = sol.fun
    inl = np.abs(res) < 3 * ECHO_SCALE
    pred = predicted(q)[rows, edge]
    return ScaleFit(float(q[5]), sigma, float(q[0]), q[1:5].copy(), index[use][rows], edge,
                    dm[rows], pred,
                    float(np.sqrt(np.mean(res[inl] ** 2))) if inl.any() else float("nan"))


# -- steps 3 and 4 --------------------------------------------------------------------------
@dataclass(frozen=True)
class Focus:
    """What the focusing objective needs: record spectra, the geometry, and which echo
    terms count (`with_velocities`)."""

    model: PropagationModel        # the base model (transducer, band)
    bins: NDArray[np.intp]         # band bins used
    y: NDArray[np.complex64]       # (n, n_bins) Z_i*·S·H / (‖Z_i‖ ‖S H‖)
    norm: FloatArray               # (n,) ‖Z_i‖·‖S H‖ (the amplitudes of step 4 need it)
    dist: FloatArray               # (n, 4) edge distances [m]
    window_end: float              # end of the crosstalk window [s]
    terms: dict[str, NDArray[np.bool_]] = dataclasses.field(default_factory=dict)
    arrival: dict[str, FloatArray] = dataclasses.field(default_factory=dict)

    def with_velocities(self, a0: float, s0: float) -> Focus:
        """The terms for group velocities a0, s0 [m/s] at f_c: arrival[m] = 2d/c_g,m (n, 4);
        a term counts inside the live record (after the crosstalk window, before the end),
        and an S0 term only `ECHO_CLEARANCE` from every A0 echo and every other S0 echo."""
        fc = float(self.model.center_frequency or 1.0)
        duration = self.model.n_samples / self.model.sampling_rate
        arrival = {"A0": 2.0 * self.dist / a0, "S0": 2.0 * self.dist / s0}
        terms = {m: (t > self.window_end + 0.5 / fc) & (t < duration - 2.0 / fc)
                 for m, t in arrival.items()}
        t_s0 = arrival["S0"]
        for j in range(self.dist.shape[1]):
            terms["S0"] &= np.abs(t_s0 - arrival["A0"][:, [j]]) > ECHO_CLEARANCE
            clear = np.abs(t_s0 - t_s0[:, [j]]) > ECHO_CLEARANCE
            clear[:, j] = True
            terms["S0"] &= clear
        return dataclasses.replace(self, terms=terms, arrival=arrival)

    def curve(self, thickness: float, scale: float,
              modes: tuple[str, ...] = ("A0", "S0")) -> dict[str, FloatArray]:
        """|Σ_f y e^{−2i k_m d}| per mode, (n, 4), zero outside `terms` (phases in float32,
        as in `PropagationModel.transfer`)."""
        f = self.model.frequency[self.bins]
        curves = unit_curves(self.model.material, float(f[-1]) * thickness)
        out = {}
        for m in modes:
            keep = self.terms[m]
            k = curves.wavenumber(m, f, thickness, scale).astype(np.float32)
            rec, edge = np.nonzero(keep)
            phase = (2.0 * self.dist[rec, edge]).astype(np.float32)[:, None] * k[None, :]
            cos, sin = np.cos(phase), np.sin(phase)
            yr, yi = self.y.real[rec], self.y.imag[rec]
            re = np.einsum("nf,nf->n", yr, cos) + np.einsum("nf,nf->n", yi, sin)
            im = np.einsum("nf,nf->n", yi, cos) - np.einsum("nf,nf->n", yr, sin)
            c = np.zeros(keep.shape)
            c[rec, edge] = np.hypot(re, im)
            out[m] = c
        return out


def focus_data(model: PropagationModel, windowed: FloatArray, dist: FloatArray,
               window_end: float, scale: float = 1.0) -> Focus:
    """The focusing objective's data (module docstring, 3) for records evenly subsampled;
    the terms are those of the model's group velocities × `scale` (the measured k)."""
    pick = np.unique(np.linspace(0, len(windowed) - 1, min(FOCUS_RECORDS, len(windowed)))
                     .round().astype(int))
    sh = model.spectrum
    bins = np.flatnonzero(np.abs(sh) >= FOCUS_BAND * np.abs(sh).max())
    z = rfft(windowed[pick], model.n_fft, axis=-1)[:, model.band][:, bins]
    norm = np.linalg.norm(z, axis=1) * np.linalg.norm(sh[bins])
    norm = np.where(norm > 0.0, norm, 1.0)
    y = (np.conj(z) * sh[bins][None, :] / norm[:, None]).astype(np.complex64)
    fc = float(model.center_frequency or 1.0)
    focus = Focus(model, bins, y, norm, dist[pick], window_end)
    return focus.with_velocities(scale * float(model.group_velocity("A0", fc)),
                                 scale * float(model.group_velocity("S0", fc)))


def effective_frequency(model: PropagationModel) -> float:
    """f_e = Σ f |S H|² / Σ |S H|² over the band [Hz]."""
    w = np.abs(model.spectrum) ** 2
    return float(np.sum(model.frequency * w) / np.sum(w))


def fit_thickness(focus: Focus, target_cg: float, f_e: float, stated: float
                  ) -> tuple[float, float, float, tuple[FloatArray, FloatArray], Focus]:
    """(thickness, σ, velocity scale, (grid, J/J_max), the focus of the final terms)
    maximising the focusing J (module docstring, 3) with v(d)·C_g,A0(f_e·d) = target_cg:
    first by the A0 terms alone, whose thickness then places the S0 echoes for their
    clearance (the measured k is A0's, S0 may differ by percent), then by both modes."""
    material = focus.model.material
    fc = float(focus.model.center_frequency or 1.0)
    first = _maximise(focus, target_cg, f_e, stated, ("A0",))
    curves = unit_curves(material, fc * first[0] * 1.01)
    v = tied_scale(material, target_cg, f_e, first[0])
    focus = focus.with_velocities(float(curves.group_velocity("A0", fc, first[0], v)),
                                  float(curves.group_velocity("S0", fc, first[0], v)))
    return (*_maximise(focus, target_cg, f_e, stated, ("A0", "S0")), focus)


def _maximise(focus: Focus, target_cg: float, f_e: float, stated: float,
              modes: tuple[str, ...]) -> tuple[float, float, float, tuple[FloatArray,
                                                                           FloatArray]]:
    """The search of `fit_thickness` with the J of `modes`: a 7-point grid over
    THICKNESS_RANGE, a bounded scalar search in the best bracket, the sandwich σ."""
    material = focus.model.material
    lo, hi = THICKNESS_RANGE[0] * stated, THICKNESS_RANGE[1] * stated

    def scale(t: float) -> float:
        return tied_scale(material, target_cg, f_e, t)

    def per_record(t: float) -> FloatArray:
        return sum(c.sum(axis=1) for c in focus.curve(t, scale(t), modes).values())

    grid = np.linspace(lo, hi, 7)
    values = np.array([per_record(t).sum() for t in grid])
    k = int(np.argmax(values))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    sol = minimize_scalar(lambda t: -per_record(t).sum(), bounds=(a, b), method="bounded",
                          options={"xatol": 1e-3 * stated})
    t = float(sol.x)
    h = 0.01 * stated
    jm, j0, jp = per_record(t - h), per_record(t), per_record(t + h)
    d1, d2 = (jp - jm) / (2 * h), (jp - 2 * j0 + jm) / h**2
    curv = float(d2.sum())
    # cluster-robust sandwich: neighbouring records share their interference, so the scores
    # are summed over blocks of FOCUS_BLOCK consecutive records before squaring
    blocks = np.add.reduceat(d1, np.arange(0, len(d1), FOCUS_BLOCK))
    sigma = float(np.sqrt(np.sum(blocks**2)) / abs(curv)) if curv < 0 else float("inf")
    return t, sigma, scale(t), (grid, values / values.max())


def fit_attenuation(focus: Focus, thickness: float, scale: float,
                    clearance: float = ECHO_CLEARANCE) -> tuple[float, float | None]:
    """(α, σ) [dB/m] from the A0 amplitudes of isolated first echoes (module docstring, 4):
    the nearest edge's A0 echo, inside the live record and `clearance` [s] from every other
    first-order echo of either mode. None for σ with fewer than MIN_ECHOES such echoes."""
    d = focus.dist
    rows = np.arange(len(d))
    nearest = np.argmin(d, axis=1)
    t1 = focus.arrival["A0"][rows, nearest][:, None]
    others = np.concatenate([focus.arrival["A0"], focus.arrival["S0"]], axis=1)
    mine = np.zeros(others.shape, dtype=bool)
    mine[rows, nearest] = True          # the echo itself (its own S0 is checked, not skipped)
    clear = (np.abs(others - t1) > clearance) | mine
    isolated = clear.all(axis=1) & focus.terms["A0"][rows, nearest]
    if int(isolated.sum()) < MIN_ECHOES:
        return 0.0, None
    c = focus.curve(thickness, scale)["A0"][rows, nearest]
    d1 = d[rows, nearest]
    keep = isolated & (c > 0)
    # a_i ∝ √(2d)·|c|·‖Z_i‖ (the constant ‖S H‖ factors go into ln R)
    y = np.log(c[keep] * focus.norm[keep] * np.sqrt(2.0 * d1[keep]))
    x = d1[keep]
    sol = least_squares(lambda q: q[0] - 2.0 * q[1] * x - y, [float(np.mean(y)), 0.0],
                        loss="soft_l1", f_scale=0.1)
    sigma = float(np.sqrt(_covariance(sol)[1, 1])) / NEPER_PER_DB
    return max(float(sol.x[1]) / NEPER_PER_DB, 0.0), sigma


def tied_scale(material: Material, target_cg: float, f_e: float, thickness: float) -> float:
    """The velocity scale v with v·C_g,A0(f_e·d) = target_cg at thickness d (step 3)."""
    curves = unit_curves(material, f_e * thickness * 1.01)
    return target_cg / float(curves.group_velocity("A0", f_e, thickness))
