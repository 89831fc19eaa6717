"""Bag pose source: ROS 1 and ROS 2 bags written with rosbags' writers read back exactly."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from ugw_slam.core.errors import HardwareError  # noqa: E402
from ugw_slam.io.adapters.bag import (  # noqa: E402
    ALVAR_MARKERS,
    POSE_STAMPED,
    TF_MESSAGE,
    BagPoseSource,
    BagSettings,
    message_transform,
    register_types,
    typestore_for,
)
from ugw_slam.io.adapters.base import PoseQuality  # noqa: E402
from ugw_slam.io.adapters.frames import invert, planar_pose, planar_transform  # noqa: E402

N = 12
RNG_SEED = 3


def _truth() -> tuple[np.ndarray, list[tuple[int, int]]]:
    rng = np.random.default_rng(RNG_SEED)
    poses = np.column_stack([rng.uniform(0, 1.7, N), rng.uniform(0, 1.0, N),
                             rng.uniform(-np.pi, np.pi, N)])
    stamps = [(100 + k, 250_000_000 * (k % 4)) for k in range(N)]
    return poses, stamps


class _Msgs:
    """Builds the three message types from one typestore (ROS 1 or ROS 2)."""

    def __init__(self, ts, ros: int) -> None:
        self.ts, self.ros = ts, ros
        self.t = ts.types

    def header(self, stamp, frame: str):
        time = self.t["builtin_interfaces/msg/Time"](sec=stamp[0], nanosec=stamp[1])
        h = self.t["std_msgs/msg/Header"]
        return h(seq=0, stamp=time, frame_id=frame) if self.ros == 1 else \
            h(stamp=time, frame_id=frame)

    def pose(self, xyz, yaw):
        p = self.t["geometry_msgs/msg/Point"](x=xyz[0], y=xyz[1], z=xyz[2])
        q = self.t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                   w=math.cos(yaw / 2))
        return self.t["geometry_msgs/msg/Pose"](position=p, orientation=q)

    def pose_stamped(self, stamp, xyz, yaw, frame="camera"):
        return self.t[POSE_STAMPED](header=self.header(stamp, frame), pose=self.pose(xyz, yaw))

    def alvar(self, stamp, markers):
        m = self.t["ar_track_alvar_msgs/msg/AlvarMarker"]
        items = [m(header=self.header(stamp, "camera"), id=i, confidence=0,
                   pose=self.pose_stamped(stamp, xyz, yaw)) for i, xyz, yaw in markers]
        return self.t[ALVAR_MARKERS](header=self.header(stamp, "camera"), markers=items)

    def tf(self, stamp, frames):
        v3 = self.t["geometry_msgs/msg/Vector3"]
        out = []
        for child, xyz, yaw in frames:
            q = self.pose(xyz, yaw).orientation
            tr = self.t["geometry_msgs/msg/Transform"](translation=v3(x=xyz[0], y=xyz[1],
                                                                      z=xyz[2]), rotation=q)
            out.append(self.t["geometry_msgs/msg/TransformStamped"](
                header=self.header(stamp, "camera"), child_frame_id=child, transform=tr))
        return self.t[TF_MESSAGE](transforms=out)

    def serialize(self, msg, msgtype: str) -> bytes:
        return self.ts.serialize_ros1(msg, msgtype) if self.ros == 1 else \
            self.ts.serialize_cdr(msg, msgtype)


def _write(path: Path, ros: int, topic: str, msgtype: str, messages) -> None:
    ts = typestore_for(ros)
    writer = Writer1(path) if ros == 1 else Writer2(path, version=9)
    with writer:
        conn = writer.add_connection(topic, msgtype, typestore=ts)
        for stamp, msg in messages:
            writer.write(conn, stamp[0] * 10**9 + stamp[1], _Msgs(ts, ros).serialize(msg, msgtype))


REFERENCE_XYZ, REFERENCE_YAW = (0.3, -0.2, 1.4), 0.4


def _scene(ros: int, kind: str):
    """Messages of one kind and the expected (key, stamp, T_F_X) of the robot in each."""
    poses, stamps = _truth()
    m = _Msgs(typestore_for(ros), ros)
    msgs = []
    for (x, y, yaw), st in zip(poses, stamps, strict=True):
        robot = ((x, y, 0.0), yaw)
        if kind == "alvar":
            markers = [(4, *robot)] + ([(0, REFERENCE_XYZ, REFERENCE_YAW)] if st[0] % 3 else [])
            msgs.append((st, m.alvar(st, markers)))
        elif kind == "tf":
            frames = [("ar_marker_4", *robot)] + ([("ar_marker_0", REFERENCE_XYZ, REFERENCE_YAW)]
                                                 if st[0] % 3 else [])
            msgs.append((st, m.tf(st, frames)))
        else:
            msgs.append((st, m.pose_stamped(st, *robot)))
    return msgs, poses, stamps


CASES = [(ros, kind) for ros in (1, 2) for kind in ("pose", "alvar", "tf")]


@pytest.mark.parametrize(("ros", "kind"), CASES, ids=[f"ros{r}-{k}" for r, k in CASES])
def test_bag_round_trip(tmp_path: Path, ros: int, kind: str) -> None:
    msgtype = {"pose": POSE_STAMPED, "alvar": ALVAR_MARKERS, "tf": TF_MESSAGE}[kind]
    msgs, poses, stamps = _scene(ros, kind)
    path = tmp_path / ("run.bag" if ros == 1 else "run_ros2")
    _write(path, ros, "/tracker", msgtype, msgs)
    reference = {"pose": None, "alvar": 0, "tf": "ar_marker_0"}[kind]
    robot = {"pose": 4, "alvar": 4, "tf": "ar_marker_4"}[kind]
    master = (0.1, 0.05, 0.0, 0.2) if reference is not None else (0.0, 0.0, 0.0, 0.0)
    src = BagPoseSource(BagSettings(path=str(path), topic="/tracker", robot=robot,
                                    reference=reference, master_in_plate=master))
    assert len(src) == N
    # the decoded message transforms are bit-identical to what was written
    m = _Msgs(typestore_for(ros), ros)
    for k, ((x, y, yaw), st) in enumerate(zip(poses, stamps, strict=True)):
        p = m.pose((x, y, 0.0), yaw)
        assert np.array_equal(src.raw[k], message_transform(p.position, p.orientation))
        assert src.readings[k].timestamp == st[0] + 1e-9 * st[1]
    got = src.poses()
    if reference is None:
        # the message frame is the plate frame: poses come back exactly (yaw to 1 ulp-scale)
        np.testing.assert_array_equal(got[:, :2], poses[:, :2])
        np.testing.assert_allclose(got[:, 2], poses[:, 2], rtol=0, atol=1e-14)
        assert all(r.quality is PoseQuality.GOOD for r in src.readings)
        return
    ref = m.pose(REFERENCE_XYZ, REFERENCE_YAW)
    t_f_m = message_transform(ref.position, ref.orientation)
    expected = np.array([planar_pose(planar_transform(*master) @ invert(t_f_m) @ t)
                         for t in src.raw])
    np.testing.assert_array_equal(got, expected)  # exact: same chain on the decoded matrices
    closed_form = np.array([planar_pose(
        planar_transform(*master) @ invert(planar_transform(*REFERENCE_XYZ, REFERENCE_YAW))
        @ planar_transform(x, y, 0.0, yaw)) for x, y, yaw in poses])
    np.testing.assert_allclose(got, closed_form, rtol=0, atol=1e-12)
    # first message (sec 100 % 3 != 0 -> has the reference); sec 102, 105 ... reuse the cache
    qualities = [r.quality for r in src.readings]
    assert qualities == [PoseQuality.DEGRADED if (100 + k) % 3 == 0 else PoseQuality.GOOD
                         for k in range(N)]
    assert src.at(99.0).quality is PoseQuality.LOST
    assert src.at(stamps[5][0] + 1e-9 * stamps[5][1]) is src.readings[5]
    assert src.latest() is src.readings[0] and src.latest() is src.readings[1]


def test_ros1_store_lacks_tfmessage_until_registered() -> None:
    ts = get_typestore(Stores.ROS1_NOETIC)
    assert TF_MESSAGE not in ts.types
    register_types(ts)
    assert TF_MESSAGE in ts.types and ALVAR_MARKERS in ts.types


def test_bag_errors(tmp_path: Path) -> None:
    with pytest.raises(HardwareError, match="no such bag"):
        BagPoseSource(BagSettings(path=str(tmp_path / "none.bag")))
    msgs, _, _ = _scene(1, "pose")
    path = tmp_path / "p.bag"
    _write(path, 1, "/tracker", POSE_STAMPED, msgs)
    with pytest.raises(HardwareError, match="'/other' not in the bag"):
        BagPoseSource(BagSettings(path=str(path), topic="/other"))
    with pytest.raises(HardwareError, match="reference must be unset"):
        BagPoseSource(BagSettings(path=str(path), topic="/tracker", reference=0))
    bad = tmp_path / "bad.bag"
    bad.write_bytes(b"#ROSBAG V2.0\nnot really")
    with pytest.raises(HardwareError, match="cannot read bag"):
        BagPoseSource(BagSettings(path=str(bad)))
