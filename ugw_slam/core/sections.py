"""The sections of the configuration: one frozen dataclass per TOML table.

Each field declares its admissible range or choices in its metadata (`_num`, `_choice`,
`_registered`), and every section validates itself on construction with messages that name
``section.key``. `ugw_slam.core.config.Config` holds one of each (and re-exports them).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ugw_slam.core.registry import registered_names
from ugw_slam.core.validation import _choice, _num, _registered, validate


class _Section:
    """Validates itself on construction; `section` names it in error messages."""

    section = ""
    #: keys this section no longer has → what to do instead (named in the error)
    retired: ClassVar[dict[str, str]] = {}

    def __post_init__(self) -> None:
        validate(self, self.section, registered_names)


@dataclass(frozen=True)
class MaterialConfig(_Section):
    """Isotropic plate material: from (E, ν, ρ), or from bulk velocities when both are set."""

    section = "material"

    name: str = "steel"
    youngs_modulus: float = _num(210e9, 0.0, lo_open=True, doc="E [Pa]")
    poisson_ratio: float = _num(0.30, 0.0, 0.5, hi_open=True, doc="ν [-]")
    density: float = _num(7850.0, 0.0, lo_open=True, doc="ρ [kg/m³]")
    longitudinal_velocity: float | None = _num(None, 0.0, lo_open=True, doc="c_L [m/s]")
    transverse_velocity: float | None = _num(None, 0.0, lo_open=True, doc="c_T [m/s]")


@dataclass(frozen=True)
class PlateConfig(_Section):
    """The simulated plate: W×H rectangle, its corner at (x0, y0) in the world, rotated."""

    section = "plate"

    width: float = _num(1.7, 0.0, 1000.0, lo_open=True, doc="long side [m]")
    height: float = _num(1.0, 0.0, 1000.0, lo_open=True, doc="short side [m]")
    thickness: float = _num(0.006, 0.0, 0.1, lo_open=True, doc="[m]")
    angle_deg: float = _num(0.0, -360.0, 360.0, doc="rotation of the plate frame [deg]")
    x0: float = _num(0.0, -1e6, 1e6, doc="bottom-left corner in the world frame [m]")
    y0: float = _num(0.0, -1e6, 1e6, doc="bottom-left corner in the world frame [m]")


@dataclass(frozen=True)
class SignalConfig(_Section):
    """Excitation and acquisition."""

    section = "signal"

    sampling_rate: float = _num(1.25e6, 50e3, 100e6, doc="[Hz]")
    center_frequency: float = _num(100e3, 1e3, 2e6, doc="burst centre frequency [Hz]")
    cycles: int = _num(2, 1, 50, doc="cycles of the Hann-windowed tone burst")
    record_duration: float = _num(1.6e-3, 1e-5, 0.1, doc="length of one received record [s]")


@dataclass(frozen=True)
class SensingConfig(_Section):
    """Correlation with the propagation model (eq. 3.1), envelope (3.2), first echo (Alg. 3)."""

    section = "sensing"

    r_max: float = _num(2.0, 0.0, 20.0, lo_open=True, doc="largest reflector distance [m]")
    r_step: float = _num(0.005, 0.0, 0.1, lo_open=True, doc="r grid step [m]")
    detector: str = _registered("pursuit", "detector", doc="first-echo detector")
    prominence_percentile: float = _num(80.0, 0.0, 100.0, doc="k of Algorithm 3 [%]")
    a0_weight: float = _num(1.0, 0.0, doc="A0 weight in the propagation model")
    s0_weight: float = _num(0.2, 0.0, doc="S0 weight in the propagation model")
    r_oversample: int = _num(2, 1, 16, doc="correlation grid step is r_step / r_oversample "
                             "(z'(r) oscillates with period ≈ λ_A0/2 ≈ 1 cm)")
    crosstalk_window_start: float = _num(80e-6, 0.0, 0.01,
                                         doc="signal zeroed before this time [s]")
    crosstalk_window_end: float = _num(120e-6, 0.0, 0.01,
                                       doc="end of the raised-cosine ramp to 1 [s]")
    no_echo_sigma: float = _num(5.0, 0.0, 100.0,
                                doc="no echo when max envelope < this × noise std of z'(r)")
    pursuit_iterations: int = _num(8, 1, 100, doc="matching-pursuit atoms per signal")
    pursuit_relative_threshold: float = _num(0.3, 0.0, 1.0, lo_open=True,
                                             doc="first echo: nearest atom ≥ this × strongest")


@dataclass(frozen=True)
class PropagationConfig(_Section):
    """The propagation model the detector and beamformer use, relative to the stated one
    (`ugw_slam.physics.propagation.PropagationModel`); `ugw process` estimates it first."""

    section = "propagation"

    velocity_scale: float = _num(1.0, 0.5, 2.0,
                                 doc="model/stated ratio of every phase and group velocity")
    thickness: float | None = _num(None, 0.0, 0.1, lo_open=True,
                                   doc="model plate thickness [m]; None: plate.thickness")
    transducer_center_shift: float = _num(0.0, -0.5, 0.5,
                                          doc="transducer centre over the burst's, minus 1")
    transducer_bandwidth: float | None = _num(None, 0.05, 5.0,
                                              doc="pulse-echo −6 dB bandwidth over the "
                                                  "transducer centre; None: flat")
    attenuation_db_per_m: float = _num(0.0, 0.0, 200.0,
                                       doc="amplitude loss along the path [dB/m]")
    calibrate: bool = True  # ugw process: estimate the keys above from the recording first
    online: bool = False  # ugw explore/live: re-estimate them as the records accumulate
    # (tracker poses), or estimate the echoes' distance scale κ (--backend factor-graph)
    online_prior: float = _num(0.15, 0.0, 0.5, hi_open=True,
                               doc="until the estimate is confident the waves may be this "
                                   "share slower than the model: the clearance bound takes "
                                   "echo distances times 1 − online_prior; the factor "
                                   "graph's prior std of κ")
    online_first: int = _num(32, 8, 100_000,
                             doc="mapped records at the first online estimate (then at "
                                 "twice as many)")
    online_last: int = _num(512, 8, 100_000,
                            doc="mapped records after which the model is kept and the "
                                "stored records are released")
    online_confidence: float = _num(0.01, 0.0, 0.5, lo_open=True,
                                    doc="relative standard error of the A0 group velocity "
                                        "below which an online estimate is confident")


@dataclass(frozen=True)
class SimulationConfig(_Section):
    """Pulse-echo simulator: what the synthetic signal contains."""

    section = "simulation"

    snr_db: float = _num(20.0, -20.0, 200.0, doc="strongest echo peak over noise std [dB]")
    a0_weight: float = _num(1.0, 0.0, doc="true A0 amplitude")
    s0_weight: float = _num(0.2, 0.0, doc="true S0 amplitude relative to A0")
    second_order: bool = True
    crosstalk: bool = True
    velocity_scale: float = _num(1.0, 0.5, 2.0,
                                 doc="true/stated ratio of every phase and group velocity "
                                     "(mismatch)")
    thickness: float | None = _num(None, 0.0, 0.1, lo_open=True,
                                   doc="true plate thickness [m]; None: plate.thickness")
    transducer_center_shift: float = _num(0.0, -0.5, 0.5,
                                          doc="true transducer centre over the burst's, "
                                              "minus 1")
    transducer_bandwidth: float | None = _num(None, 0.05, 5.0,
                                              doc="true pulse-echo −6 dB bandwidth over the "
                                                  "transducer centre; None: flat")
    attenuation_db_per_m: float = _num(0.0, 0.0, 200.0,
                                       doc="true amplitude loss along the path [dB/m]")
    outlier_rate: float = _num(0.0, 0.0, 1.0, doc="share of measurements with a spurious echo")
    dropout_rate: float = _num(0.0, 0.0, 1.0, doc="share of measurements with a dropped echo")
    crosstalk_amplitude: float = _num(10.0, 0.0, 1e4,
                                      doc="direct-wave peak over the strongest echo peak")
    crosstalk_ringdown: float = _num(15e-6, 0.0, 1e-3, lo_open=True,
                                     doc="transducer ring-down time constant [s]")
    tracker_position_noise: float = _num(0.002, 0.0, 1.0,
                                         doc="simulated dataset: tracker position std [m]")
    tracker_yaw_noise_deg: float = _num(0.5, 0.0, 90.0,
                                        doc="simulated dataset: tracker heading std [deg]")
    tracker_dropout_rate: float = _num(0.0, 0.0, 1.0,
                                       doc="simulated dataset: share of rows without a "
                                           "tracker pose (NaN)")


@dataclass(frozen=True)
class MappingConfig(_Section):
    """Beamforming map, grids (ch. 3 and 4) and radius grid."""

    section = "mapping"
    retired = {"grid_margin": "the grids grow with the mapped area; delete the key (the "
                              "live loop's workspace is explorer.lab_half_extent)"}

    cell_size: float = _num(0.01, 0.001, 0.2, doc="grid cell side [m]")
    beta: float = _num(0.2, 0.0, 0.5, hi_open=True, doc="ISM floor β (eq. 3.7)")
    sigma: float = _num(0.02, 0.0, 1.0, lo_open=True, doc="ISM spread σ [m] (eq. 3.7)")
    delta: float = _num(0.2, 0.0, 1.0, lo_open=True, hi_open=True,
                        doc="in-plate threshold of the occupancy grid")
    inplate_threshold: float = _num(0.3, 0.0, 1.0, lo_open=True, hi_open=True,
                                    doc="in-plate threshold of the ch. 4 grid")
    logodds_clamp: float = _num(6.0, 0.0, 50.0, lo_open=True, doc="|log-odds| bound")
    theta_step_deg: float = _num(0.5, 0.01, 10.0, doc="beamforming map angle step [deg]")
    r_step: float = _num(0.005, 0.0005, 0.05, doc="beamforming map r step [m]")
    doa_outside: float = _num(0.8, 0.5, 1.0, hi_open=True,
                              doc="ch. 4 DOA model: outside probability far beyond the edge")
    doa_reach: float = _num(0.3, 0.0, 10.0,
                            doc="ch. 4 DOA model: reach beyond the echo circle [m]")
    doa_refresh: int = _num(1, 1, 1000,
                            doc="ch. 4 grid: recompute the edge estimate every N updates")
    inplate_gate_margin: float = _num(0.0, 0.0, 10.0,
                                      doc="ch. 4 disk votes only this far outside M̂ [m]")


@dataclass(frozen=True)
class ExplorerConfig(_Section):
    """Frontier exploration (sections 3.1.3-3.1.7)."""

    section = "explorer"
    retired = {"grid_half_extent": "the grids grow with the mapped area; delete the key"}

    strategy: str = _registered("proposed", "strategy", doc="goal selection")
    grid: str = _registered("occupancy", "grid", doc="occupancy (ch. 3) or inplate (ch. 4)")
    alpha: float = _num(0.7, 0.0, 1.0, doc="utility weight α (eq. 3.16)")
    s_exp: float = _num(0.20, 0.0, 10.0, lo_open=True, doc="step before replanning [m]")
    rho: float = _num(0.15, 0.0, 5.0, doc="radius-grid validity threshold ρ [m]")
    measure_step: float = _num(0.02, 0.001, 1.0, doc="travel Δ between measurements [m]")
    max_distance: float = _num(30.0, 0.0, 1e4, lo_open=True, doc="hard path-length limit [m]")
    start_x: float = _num(0.2, doc="sensor start in the plate frame [m]")
    start_y: float = _num(0.2, doc="sensor start in the plate frame [m]")
    start_heading_deg: float | None = _num(None, -360.0, 360.0,
                                           doc="heading the robot is set down with [deg, "
                                               "plate frame]; None: drawn from the seed")
    lab_half_extent: float = _num(2.2, 0.1, 20.0,
                                  doc="half side of the square around the tracked start that "
                                      "`ugw live` keeps the sensor in [m] (the lab's "
                                      "workspace; the maps grow regardless)")
    safety_margin: float | None = _num(None, 0.0, 1.0,
                                       doc="least echo-proven edge clearance along a path "
                                           "[m]; None: sensing blind range + 1.5 cm")
    echo_gate: float = _num(0.03, 0.0, 10.0,
                            doc="drop a first echo this far above the bound of earlier ones [m]")
    echo_tolerance: float = _num(0.02, 0.0, 1.0,
                                 doc="echo overestimate allowed for in the clearance bound [m]")
    outside_threshold: float = _num(0.8, 0.5, 1.0,
                                    doc="grid value above which a cell is known outside")
    bootstrap_measurements: int = _num(3, 1, 100,
                                       doc="measurements at the start, mapped together: the echo "
                                           "gate hears the one nearest their median first")
    pose_jump_tolerance: float = _num(0.04, 0.0, 10.0, lo_open=True,
                                      doc="reject a tracker position farther than this from "
                                          "where the drive commands since the last accepted "
                                          "one put the sensor [m]")
    max_pose_losses: int = _num(5, 1, 100_000,
                                doc="consecutive measurements without an accepted tracker "
                                    "pose before the run stops (tracker_lost)")
    max_lost_records: int = _num(5, 1, 100_000,
                                 doc="consecutive unprocessable records before the run stops "
                                     "(signal_lost)")
    max_rejected_echoes: int = _num(10, 1, 100_000,
                                    doc="consecutive rejected first echoes before the run "
                                        "stops (inconsistent_estimate)")
    consistency_window: int = _num(20, 1, 100_000,
                                   doc="measurements over which rejected echoes and pose jumps "
                                       "are counted")
    max_rejected_echo_share: float = _num(0.75, 0.0, 1.0, lo_open=True,
                                          doc="share of rejected echoes in the window above "
                                              "which the run stops (inconsistent_estimate)")
    max_pose_jump_share: float = _num(0.5, 0.0, 1.0, lo_open=True,
                                      doc="share of rejected pose jumps in the window above "
                                          "which the run stops (inconsistent_estimate)")


@dataclass(frozen=True)
class RobotConfig(_Section):
    """The simulated robot: the thesis' particle or a unicycle with a sensor offset."""

    section = "robot"

    kind: str = _registered("particle", "robot", doc="simulated robot")
    sensor_offset_x: float = _num(0.32, -2.0, 2.0, doc="sensor ahead of rotation centre [m]")
    sensor_offset_y: float = _num(0.0, -2.0, 2.0, doc="sensor left of rotation centre [m]")
    max_speed: float = _num(0.1, 0.0, 5.0, lo_open=True, doc="[m/s]")
    max_turn_rate_deg: float = _num(45.0, 0.0, 1e3, lo_open=True, doc="[deg/s]")
    slip_noise: float = _num(0.0, 0.0, 1.0, doc="wheel slip std, share of commanded motion")
    pose_noise: float = _num(0.0, 0.0, 1.0, doc="std of the reported position [m]")


@dataclass(frozen=True)
class BackendConfig(_Section):
    """Pose backend: ground truth (thesis), factor graph (gtsam iSAM2) or EKF (filterpy)."""

    section = "backend"

    kind: str = _registered("ground-truth", "backend", doc="pose backend")
    odometry_translation_noise: float = _num(0.05, 0.0, 1.0,
                                             doc="std per metre travelled, share [-]")
    odometry_rotation_noise_deg_per_m: float = _num(2.0, 0.0, 90.0, doc="[deg/m]")
    echo_range_sigma: float = _num(0.003, 0.0, 1.0, lo_open=True,
                                   doc="echo range std of the factor graph's echo factors [m]")
    ekf_echo_range_sigma: float = _num(0.01, 0.0, 1.0, lo_open=True,
                                       doc="echo range std of the EKF's updates [m]")
    huber_k: float = _num(1.345, 0.0, 100.0, lo_open=True,
                          doc="threshold k of the robust kernel (Huber or Cauchy) [σ]")
    robust_kernel: str = _choice("cauchy", ("huber", "cauchy"),
                                 doc="M-estimator of the echo-range factors (k = huber_k)")
    odometry_turn_noise: float = _num(0.01, 0.0, 1.0,
                                      doc="yaw std per radian turned, share [-]")
    odometry_min_sigma: float = _num(1e-4, 0.0, 1.0, lo_open=True,
                                     doc="floor of the odometry translation std [m]")
    odometry_min_yaw_sigma_deg: float = _num(0.01, 0.0, 90.0, lo_open=True,
                                             doc="floor of the odometry yaw std [deg]")
    initial_pose_sigma: float = _num(0.001, 0.0, 10.0, lo_open=True,
                                     doc="std of the known start position [m]")
    initial_yaw_sigma_deg: float = _num(0.1, 0.0, 180.0, lo_open=True,
                                        doc="std of the known start heading [deg]")
    external_pose_sigma: float = _num(0.005, 0.0, 10.0, lo_open=True,
                                      doc="AR-tag / tracker position std [m]")
    external_yaw_sigma_deg: float = _num(1.0, 0.0, 180.0, lo_open=True,
                                         doc="AR-tag / tracker heading std [deg]")
    tracker_fix_every: int = _num(0, 0, 1_000_000,
                                  doc="SLAM mode: give the backend the tracker's pose on "
                                      "measurements 0, N, 2N, …: a length and world frame "
                                      "the echoes and wheels lack (an AR-tag camera that "
                                      "sees the crawler now and then); 0: never")
    plate_prior_sigma: float = _num(0.05, 0.0, 10.0, lo_open=True,
                                    doc="std of the initial edge offsets r_k [m]")
    plate_prior_theta_sigma_deg: float = _num(3.0, 0.0, 90.0, lo_open=True,
                                              doc="std of the initial plate angle θ0 [deg]")
    echo_gate: float = _num(0.15, 0.0, 10.0, lo_open=True,
                            doc="largest |predicted − measured| echo accepted [m]")
    further_echoes: bool = True  # the second echo too (the loop passes d* and the next one)
    further_echo_gate: float = _num(0.02, 0.0, 10.0, lo_open=True,
                                    doc="largest |predicted − measured| of a further echo [m]")
    missed_echo_gate: float = _num(0.05, 0.0, 10.0, lo_open=True,
                                   doc="a first echo this much longer than the nearest edge's "
                                       "prediction goes to an edge predicting it this well [m]")
    plate_stable_tolerance: float = _num(0.02, 0.0, 10.0, lo_open=True,
                                         doc="largest corner change of a stable estimate [m]")
    plate_stable_count: int = _num(5, 1, 10000,
                                   doc="consecutive stable rectangle estimates before seeding")
    gate_sigmas: float = _num(3.0, 0.0, 100.0, lo_open=True,
                              doc="gate widening per edge std, and the EKF innovation gate")
    unseen_edge_sigma: float = _num(0.5, 0.0, 100.0, lo_open=True,
                                    doc="prior std of an edge no stored echo supports [m]")
    seen_edge_echoes: int = _num(3, 1, 10000, doc="stored echoes that make an edge 'seen'")
    relinearize_threshold: float = _num(0.01, 0.0, 10.0, lo_open=True,
                                        doc="iSAM2 relinearisation threshold of the poses")
    relinearize_plate_theta_deg: float = _num(0.25, 0.0, 90.0, lo_open=True,
                                              doc="iSAM2 relinearisation threshold of θ0 [deg]")
    relinearize_skip: int = _num(1, 1, 1000, doc="iSAM2 relinearisation interval [updates]")
    rebuild_tolerance: float = _num(0.01, 0.0, 10.0, lo_open=True,
                                    doc="rebuild the maps when an estimated sensor position "
                                        "moved by more than this [m]")
    odometry_bias: bool = True  # factor graph: estimate the run's odometry scale/heading bias
    bias_scale_sigma: float = _num(0.05, 0.0, 1.0, lo_open=True,
                                   doc="prior std of the odometry scale bias [-]")
    bias_heading_sigma_deg_per_m: float = _num(2.0, 0.0, 90.0, lo_open=True,
                                               doc="prior std of the heading drift [deg/m]")
