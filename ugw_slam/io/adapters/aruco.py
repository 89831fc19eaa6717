"""Camera pose source with OpenCV ≥ 5 ArUco/AprilTag bundles (lab setup of thesis 3.2.3).

Detection uses `cv2.aruco.ArucoDetector`; each rigid bundle of tags is a `cv2.aruco.Board`,
`board.matchImagePoints` pairs the detected corners with the bundle's 3-D corners, and
`cv2.solvePnP` (planar IPPE, refined by Levenberg–Marquardt) gives the bundle pose; the old
`estimatePose*` helpers no longer exist in OpenCV 5. Alvar's own codes are not in OpenCV's
dictionaries, so bundles are printed as ArUco or AprilTag (scripts/make_tag_bundle.py).

`ArucoPoseSource` gives the frames (camera, bundles, plate, robot, sensor) and the transform
chain from the camera to the plate frame.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import HardwareError
from ugw_slam.io.adapters.base import PoseQuality, PoseReading
from ugw_slam.io.adapters.frames import Matrix, invert, planar_pose, planar_transform, transform

try:
    import cv2
except ImportError as _exc:  # pragma: no cover - exercised only without the extra
    raise ImportError("the aruco pose source needs OpenCV >= 5: "
                      "pip install 'ugw-slam[hardware]'") from _exc

def _check_opencv() -> None:
    if not hasattr(cv2, "aruco") or not hasattr(cv2.aruco, "ArucoDetector"):
        raise HardwareError(f"OpenCV {cv2.__version__} lacks cv2.aruco.ArucoDetector; "
                            "install opencv-python-headless >= 5")


def from_rvec_tvec(rvec: ArrayLike, tvec: ArrayLike) -> Matrix:
    r, _ = cv2.Rodrigues(np.asarray(rvec, dtype=float))
    return transform(r, tvec)


# -- bundles ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class TagBundle:
    """A rigid set of coplanar, upright square tags: ids, black-square side `size` [m] and
    centres [m] in the bundle frame (x right, y up the print, z out of the paper)."""

    ids: tuple[int, ...] = (0, 1, 2, 3)
    size: float = 0.10
    centers: tuple[tuple[float, float], ...] = ((0.0, 0.0), (0.25, 0.0), (0.25, 0.25),
                                                (0.0, 0.25))
    master_id: int = 0

    def __post_init__(self) -> None:
        unique = len(set(self.ids)) == len(self.ids)
        if len(self.ids) != len(self.centers) or not self.ids or not unique:
            raise HardwareError(f"tag bundle: need unique ids, one centre each, got ids "
                                f"{self.ids} and {len(self.centers)} centres")
        if self.master_id not in self.ids:
            raise HardwareError(f"tag bundle: master_id {self.master_id} is not in {self.ids}")
        if not self.size > 0:
            raise HardwareError(f"tag bundle: size must be positive, got {self.size!r}")

    def corners(self) -> NDArray[np.float32]:
        """(K, 4, 3) tag corners in the bundle frame, in ArUco order TL, TR, BR, BL."""
        h = self.size / 2.0
        local = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
        c = np.array([[cx, cy, 0.0] for cx, cy in self.centers])
        return (c[:, None, :] + local[None]).astype(np.float32)

    def master_transform(self) -> Matrix:
        """T_B_M: the master tag's centre in the bundle frame."""
        cx, cy = self.centers[self.ids.index(self.master_id)]
        return planar_transform(cx, cy)

    def board(self, dictionary: Any) -> Any:
        return cv2.aruco.Board(list(self.corners()), dictionary, np.array(self.ids, np.int32))


def dictionary(name: str) -> Any:
    """A predefined ArUco/AprilTag dictionary by name, e.g. "DICT_APRILTAG_36h11"."""
    _check_opencv()
    if not name.startswith("DICT_") or not hasattr(cv2.aruco, name):
        raise HardwareError(f"aruco.dictionary: unknown dictionary {name!r} "
                            "(e.g. DICT_APRILTAG_36h11, DICT_4X4_50; Alvar codes are not "
                            "available in OpenCV)")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def bundle_image(bundle: TagBundle, dictionary_name: str, pixels_per_metre: float,
                 margin: float = 0.02) -> tuple[NDArray[np.uint8], Matrix]:
    """Printable white sheet with the bundle's tags, and the 3×3 map A from image pixel
    (u, v, 1) to bundle-frame metres (X, Y, 1) (pixel centres at integer coordinates)."""
    d = dictionary(dictionary_name)
    half = bundle.size / 2.0
    xs = [c[0] for c in bundle.centers]
    ys = [c[1] for c in bundle.centers]
    xmin, xmax = min(xs) - half - margin, max(xs) + half + margin
    ymin, ymax = min(ys) - half - margin, max(ys) + half + margin
    ppm = float(pixels_per_metre)
    width, height = round((xmax - xmin) * ppm), round((ymax - ymin) * ppm)
    side = round(bundle.size * ppm)
    img = np.full((height, width), 255, np.uint8)
    for tag_id, (cx, cy) in zip(bundle.ids, bundle.centers, strict=True):
        u0 = round((cx - half - xmin) * ppm)
        v0 = round((ymax - cy - half) * ppm)
        img[v0:v0 + side, u0:u0 + side] = cv2.aruco.generateImageMarker(d, tag_id, side, 1)
    a = np.array([[1.0 / ppm, 0.0, xmin + 0.5 / ppm], [0.0, -1.0 / ppm, ymax - 0.5 / ppm],
                  [0.0, 0.0, 1.0]])
    return img, a


# -- pose source -----------------------------------------------------------------------------

@dataclass(frozen=True)
class ArucoSettings:
    """`[lab.aruco]` of the lab TOML (docs/hardware.md); metres, radians, pixels."""

    camera_matrix: tuple[tuple[float, float, float], ...] = ((1380.0, 0.0, 960.0),
                                                             (0.0, 1380.0, 540.0),
                                                             (0.0, 0.0, 1.0))
    dist_coeffs: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    dictionary: str = "DICT_APRILTAG_36h11"
    reference: TagBundle = field(default_factory=TagBundle)
    master_in_plate: tuple[float, float, float, float] = (-0.40, 0.0, 0.0, 0.0)
    robot: TagBundle = field(default_factory=lambda: TagBundle(
        ids=(4, 5, 6, 7), size=0.06, centers=((0.0, 0.0), (0.12, 0.0), (0.12, 0.12),
                                              (0.0, 0.12)), master_id=4))
    bundle_in_robot: tuple[float, float, float, float] = (-0.06, -0.06, 0.15, 0.0)
    sensor_offset: tuple[float, float] = (0.32, 0.0)
    max_reprojection_error: float = 1.5

    def __post_init__(self) -> None:
        k = np.asarray(self.camera_matrix, dtype=float)
        if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
            raise HardwareError(f"lab.aruco.camera_matrix: expected a 3×3 intrinsic matrix, "
                                f"got {self.camera_matrix!r}")
        if set(self.reference.ids) & set(self.robot.ids):
            raise HardwareError("lab.aruco: reference and robot bundles share tag ids")
        dictionary(self.dictionary)


@dataclass(frozen=True)
class BundlePose:
    """T_C_X of one bundle with its support (tags seen) and RMS reprojection error [px]."""

    transform: Matrix
    tags_seen: int
    rms_px: float


class ArucoPoseSource:
    """Robot pose in the plate frame from camera frames (the chain below).

    `frames` yields (timestamp, image); `latest()` takes the next frame. `estimate(image, t)`
    is the per-frame core.

    Frames (right-handed, metres). T_A_B is the 4×4 pose of frame B expressed in frame A,
    so a point maps as p_A = T_A_B p_B.

    - C, camera: OpenCV optical frame, x right, y down, z along the optical axis.
    - B, reference bundle: the printed sheet of the fixed bundle near the plate; origin at
      the bundle's (0, 0), x to the right of the upright print, y up the print, z out of the
      paper. Tag centres `TagBundle.centers` are given in this frame. T_C_B comes from
      solvePnP.
    - M, master tag: the master tag's centre, axes parallel to B; T_B_M is a translation by
      the master's centre (identity when the master sits at the bundle origin, the default).
    - P, plate: origin at the plate's bottom-left corner, x along the long side, z out of the
      top face. The measured placement of the master tag, `master_in_plate` =
      (x, y, z, yaw), is T_P_M, so T_M_P = T_P_M⁻¹ (the master's "known offset from the plate
      corner").
    - T, robot bundle: the sheet of tags on the robot, defined like B; T_C_T from solvePnP.
    - R, robot: the rotation centre projected on the plate, x forward, z up; the mounting of
      the robot bundle `bundle_in_robot` = (x, y, z, yaw) is T_R_T.
    - S, sensor: the transducer midpoint, T_R_S = translation by `sensor_offset` (32 cm
      ahead).

    Chain: T_C_P = T_C_B · T_B_M · T_M_P;  T_C_R = T_C_T · T_R_T⁻¹;
    T_P_R = T_C_P⁻¹ · T_C_R;  T_P_S = T_P_R · T_R_S. The reported pose is (x, y, yaw) of
    T_P_R, yaw = atan2(R₁₀, R₀₀).

    The camera is assumed fixed: when the reference bundle is not visible, the last T_C_P is
    reused and the reading is DEGRADED.
    """

    def __init__(self, settings: ArucoSettings,
                 frames: Iterable[tuple[float, NDArray[np.uint8]]] | None = None) -> None:
        _check_opencv()
        self.settings = settings
        d = dictionary(settings.dictionary)
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._detector = cv2.aruco.ArucoDetector(d, params)
        self._reference = settings.reference.board(d)
        self._robot = settings.robot.board(d)
        self._k = np.asarray(settings.camera_matrix, dtype=np.float64)
        self._dist = np.asarray(settings.dist_coeffs, dtype=np.float64)
        self.t_b_m = settings.reference.master_transform()
        self.t_m_p = invert(planar_transform(*settings.master_in_plate))
        self.t_r_t = planar_transform(*settings.bundle_in_robot)
        self.t_r_s = planar_transform(settings.sensor_offset[0], settings.sensor_offset[1])
        self._frames: Iterator[tuple[float, NDArray[np.uint8]]] | None = (
            iter(frames) if frames is not None else None)
        self.t_c_p: Matrix | None = None
        self.t_p_r: Matrix | None = None

    def _solve(self, board: Any, corners: Sequence[Any], ids: Any) -> BundlePose | None:
        obj, img = board.matchImagePoints(corners, ids)
        if obj is None or len(obj) < 4:
            return None
        obj = obj.reshape(-1, 3).astype(np.float64)
        img = img.reshape(-1, 2).astype(np.float64)
        ok, rvec, tvec = cv2.solvePnP(obj, img, self._k, self._dist, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            return None
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, self._k, self._dist, rvec, tvec)
        proj, _ = cv2.projectPoints(obj, rvec, tvec, self._k, self._dist)
        rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
        return BundlePose(from_rvec_tvec(rvec, tvec), len(obj) // 4, rms)

    def estimate(self, image: NDArray[np.uint8], timestamp: float) -> PoseReading:
        """Detect both bundles in one frame and chain the transforms to T_P_R."""
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        corners, ids, _ = self._detector.detectMarkers(gray)
        lost = PoseReading(np.full(3, np.nan), timestamp, PoseQuality.LOST)
        self.t_p_r = None
        if ids is None or len(ids) == 0:
            return lost
        s = self.settings
        ref = self._solve(self._reference, corners, ids)
        degraded = ref is None or ref.tags_seen < len(s.reference.ids)
        if ref is not None:
            self.t_c_p = ref.transform @ self.t_b_m @ self.t_m_p
        rob = self._solve(self._robot, corners, ids)
        if rob is None or self.t_c_p is None:
            return lost
        t_c_r = rob.transform @ invert(self.t_r_t)
        self.t_p_r = invert(self.t_c_p) @ t_c_r
        rms = max(rob.rms_px, ref.rms_px if ref is not None else 0.0)
        degraded |= rob.tags_seen < len(s.robot.ids) or rms > s.max_reprojection_error
        info = {"robot_tags": float(rob.tags_seen),
                "reference_tags": float(ref.tags_seen if ref is not None else 0),
                "rms_px": rms, "robot_z": float(self.t_p_r[2, 3])}
        quality = PoseQuality.DEGRADED if degraded else PoseQuality.GOOD
        return PoseReading(planar_pose(self.t_p_r), timestamp, quality, info)

    def sensor_xy(self) -> NDArray[np.float64] | None:
        """Sensor position (x, y) in the plate frame from the last frame's pose, T_P_R · T_R_S
        (None when that frame was LOST)."""
        if self.t_p_r is None:
            return None
        return (self.t_p_r @ self.t_r_s)[:2, 3]

    def latest(self) -> PoseReading:
        if self._frames is None:
            raise HardwareError("aruco pose source: no frame source given")
        try:
            timestamp, image = next(self._frames)
        except StopIteration:
            raise HardwareError("aruco pose source: the frame source is exhausted") from None
        return self.estimate(image, timestamp)


# -- frame sources ---------------------------------------------------------------------------

def camera_frames(device: int | str = 0) -> Iterator[tuple[float, NDArray[np.uint8]]]:
    """Frames from `cv2.VideoCapture(device)` stamped with time.monotonic()."""
    cap = cv2.VideoCapture(device)
    if not cap.isOpened():
        raise HardwareError(f"lab.aruco.camera: cannot open video device {device!r}")
    try:
        while True:
            ok, frame = cap.read()
            if not ok:
                raise HardwareError(f"lab.aruco.camera: no frame from {device!r}")
            yield time.monotonic(), frame
    finally:
        cap.release()


def image_frames(paths: Iterable[str | Path],
                 frame_period: float = 1.0) -> Iterator[tuple[float, NDArray[np.uint8]]]:
    """Frames from image files in the given order, stamped k · frame_period."""
    for k, path in enumerate(paths):
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise HardwareError(f"lab.aruco.images: cannot read image {path}")
        yield k * frame_period, img
