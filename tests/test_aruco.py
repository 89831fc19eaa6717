"""ArUco pose source on synthetic images: tag bundles rendered with a pinhole camera.

Each bundle sheet (`bundle_image`) is mapped into the camera by the plane homography
K [r1 r2 t] A (cv2.warpPerspective, 3× supersampled then area-averaged), then blurred and
given Gaussian noise. Camera 1920×1080, f = 1380 px (RealSense D435 colour class), 1–2 m from
the scene, optical axis tilted up to 35° from the plate normal. Target: median robot-pose error
≤ 5 mm and ≤ 0.5°.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from ugw_slam.core.errors import HardwareError  # noqa: E402
from ugw_slam.io.adapters.aruco import (  # noqa: E402
    ArucoPoseSource,
    ArucoSettings,
    TagBundle,
    bundle_image,
    image_frames,
    invert,
    planar_transform,
    transform,
)
from ugw_slam.io.adapters.base import PoseQuality  # noqa: E402

SIZE = (1920, 1080)
SS = 3
PPM = 4000.0  # sheet pixels per metre: tag sides 400 px and 240 px, 8 cells each


def _camera_in_plate(target: np.ndarray, distance: float, tilt: float, azimuth: float,
                     roll: float) -> np.ndarray:
    """T_P_C of a camera `distance` from `target`, optical axis `tilt` off the plate normal."""
    d = np.array([math.sin(tilt) * math.cos(azimuth), math.sin(tilt) * math.sin(azimuth),
                  math.cos(tilt)])
    z = -d
    a = np.array([math.cos(roll), math.sin(roll), 0.0])
    x = a - (a @ z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return transform(np.stack([x, y, z], axis=1), target + distance * d)


def _render(settings: ArucoSettings, sheets, t_c_sheets, rng: np.random.Generator,
            blur_sigma: float, noise_std: float) -> np.ndarray:
    k = np.asarray(settings.camera_matrix)
    s = np.array([[SS, 0.0, (SS - 1) / 2], [0.0, SS, (SS - 1) / 2], [0.0, 0.0, 1.0]])
    big = (SIZE[0] * SS, SIZE[1] * SS)
    out = np.full((big[1], big[0]), 110.0, np.float32)
    for (img, a), t in zip(sheets, t_c_sheets, strict=True):
        h = s @ k @ np.column_stack([t[:3, 0], t[:3, 1], t[:3, 3]]) @ a
        warped = cv2.warpPerspective(img, h, big, flags=cv2.INTER_LINEAR).astype(np.float32)
        mask = cv2.warpPerspective(np.full_like(img, 255), h, big,
                                   flags=cv2.INTER_LINEAR).astype(np.float32) / 255.0
        out = out * (1.0 - mask) + warped * mask
    small = cv2.resize(out, SIZE, interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), blur_sigma)
    small += rng.normal(0.0, noise_std, small.shape).astype(np.float32)
    return np.clip(np.rint(small), 0, 255).astype(np.uint8)


def _in_view(settings: ArucoSettings, t_c_x: np.ndarray, bundle: TagBundle) -> bool:
    pts = bundle.corners().reshape(-1, 3).astype(float)
    pc = pts @ t_c_x[:3, :3].T + t_c_x[:3, 3]
    uv = pc[:, :2] / pc[:, 2:] * np.diag(settings.camera_matrix)[:2] + \
        np.asarray(settings.camera_matrix)[:2, 2]
    return bool(np.all(pc[:, 2] > 0) and np.all(uv > 40) and np.all(uv < np.array(SIZE) - 40))


def _scenes(settings: ArucoSettings, n: int, rng: np.random.Generator):
    """Random robot poses and cameras with both bundles fully in view."""
    t_p_b = invert(settings.reference.master_transform() @ invert(
        planar_transform(*settings.master_in_plate)))
    cx, cy = np.mean(settings.reference.centers, axis=0)
    ref_centre = (t_p_b @ np.array([cx, cy, 0.0, 1.0]))[:3]
    while n:
        pose = np.array([rng.uniform(0.1, 0.6), rng.uniform(0.05, 0.5), rng.uniform(-np.pi, np.pi)])
        t_p_t = planar_transform(pose[0], pose[1], 0.0, pose[2]) @ \
            planar_transform(*settings.bundle_in_robot)
        target = 0.5 * (ref_centre + np.array([pose[0], pose[1], 0.0]))
        t_p_c = _camera_in_plate(target, rng.uniform(1.0, 2.0), math.radians(rng.uniform(0, 35)),
                                 rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi))
        t_c_b, t_c_t = invert(t_p_c) @ t_p_b, invert(t_p_c) @ t_p_t
        if _in_view(settings, t_c_b, settings.reference) and \
                _in_view(settings, t_c_t, settings.robot):
            n -= 1
            yield pose, t_c_b, t_c_t


def test_synthetic_bundle_pose_accuracy() -> None:
    rng = np.random.default_rng(7)
    settings = ArucoSettings()
    sheets = [bundle_image(settings.reference, settings.dictionary, PPM),
              bundle_image(settings.robot, settings.dictionary, PPM)]
    source = ArucoPoseSource(settings)
    pos_err, yaw_err, good = [], [], 0
    for pose, t_c_b, t_c_t in _scenes(settings, 16, rng):
        img = _render(settings, sheets, [t_c_b, t_c_t], rng, blur_sigma=rng.uniform(0.5, 1.2),
                      noise_std=3.0)
        reading = source.estimate(img, 0.0)
        assert reading.valid, "bundle not detected"
        good += reading.quality is PoseQuality.GOOD
        pos_err.append(1e3 * math.hypot(*(reading.pose[:2] - pose[:2])))
        yaw_err.append(math.degrees(abs(math.remainder(reading.pose[2] - pose[2], 2 * math.pi))))
    pos_err, yaw_err = np.array(pos_err), np.array(yaw_err)
    print(f"\nArUco synthetic: {len(pos_err)} images, position error median "
          f"{np.median(pos_err):.2f} mm, p90 {np.percentile(pos_err, 90):.2f} mm, "
          f"max {pos_err.max():.2f} mm; yaw error median {np.median(yaw_err):.3f} deg, "
          f"p90 {np.percentile(yaw_err, 90):.3f} deg, max {yaw_err.max():.3f} deg; "
          f"GOOD {good}/{len(pos_err)}")
    assert np.median(pos_err) <= 5.0
    assert np.median(yaw_err) <= 0.5


def test_image_files_cached_reference_and_lost(tmp_path) -> None:
    rng = np.random.default_rng(11)
    settings = ArucoSettings()
    sheets = [bundle_image(settings.reference, settings.dictionary, PPM),
              bundle_image(settings.robot, settings.dictionary, PPM)]
    pose, t_c_b, t_c_t = next(_scenes(settings, 1, rng))
    full = _render(settings, sheets, [t_c_b, t_c_t], rng, 0.8, 3.0)
    robot_only = _render(settings, sheets[1:], [t_c_t], rng, 0.8, 3.0)
    paths = [tmp_path / "full.png", tmp_path / "robot_only.png", tmp_path / "blank.png"]
    for p, img in zip(paths, [full, robot_only, np.full_like(full, 110)], strict=True):
        cv2.imwrite(str(p), img)
    source = ArucoPoseSource(settings, image_frames(paths, frame_period=0.1))
    first = source.latest()
    sensor = source.sensor_xy()
    cached, blank = source.latest(), source.latest()
    assert source.sensor_xy() is None
    assert first.quality is PoseQuality.GOOD and first.timestamp == 0.0
    assert cached.quality is PoseQuality.DEGRADED and cached.timestamp == pytest.approx(0.1)
    for r in (first, cached):
        assert math.hypot(*(r.pose[:2] - pose[:2])) < 5e-3
    expected = pose[:2] + 0.32 * np.array([math.cos(pose[2]), math.sin(pose[2])])
    assert np.hypot(*(sensor - expected)) < 5e-3
    assert blank.quality is PoseQuality.LOST and np.isnan(blank.pose).all()
    with pytest.raises(HardwareError, match="exhausted"):
        source.latest()
    with pytest.raises(HardwareError, match="cannot read image"):
        next(image_frames([tmp_path / "missing.png"]))


def test_settings_errors() -> None:
    with pytest.raises(HardwareError, match="share tag ids"):
        ArucoSettings(robot=TagBundle())
    with pytest.raises(HardwareError, match="unknown dictionary"):
        ArucoSettings(dictionary="ALVAR")
    with pytest.raises(HardwareError, match="master_id 9"):
        TagBundle(master_id=9)
