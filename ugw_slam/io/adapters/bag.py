"""Pose source replaying recorded tracker messages from ROS 1 / ROS 2 bags (rosbags).

`BagPoseSource` reads ``ar_track_alvar_msgs/AlvarMarkers``, ``tf2_msgs/TFMessage`` or
``geometry_msgs/PoseStamped`` messages of one topic and maps them to the plate frame
(T_P_R = T_P_M · T_F_M⁻¹ · T_F_T · T_R_T⁻¹; its docstring gives the frames).

rosbags' ROS 1 store has no tf2_msgs/TFMessage and no store has the Alvar messages, so
`register_types` adds them (ROS 1 bags also carry their own definitions, which AnyReader uses).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ugw_slam.core.errors import HardwareError
from ugw_slam.io.adapters.base import PoseQuality, PoseReading
from ugw_slam.io.adapters.frames import invert, planar_pose, planar_transform, transform

try:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
except ImportError as _exc:  # pragma: no cover - exercised only without rosbags
    raise ImportError("the bag pose source needs rosbags (a dependency): pip install rosbags"
                      ) from _exc

ALVAR_MARKERS = "ar_track_alvar_msgs/msg/AlvarMarkers"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"

CUSTOM_MSGS = {
    TF_MESSAGE: "geometry_msgs/TransformStamped[] transforms",
    "ar_track_alvar_msgs/msg/AlvarMarker": ("Header header\nuint32 id\nuint32 confidence\n"
                                            "geometry_msgs/PoseStamped pose"),
    ALVAR_MARKERS: "Header header\nAlvarMarker[] markers",
}


def register_types(typestore: Any) -> Any:
    """Add TFMessage and the Alvar messages to a rosbags typestore where missing."""
    types: dict[str, Any] = {}
    for name, text in CUSTOM_MSGS.items():
        if name not in typestore.types:
            types.update(get_types_from_msg(text, name))
    typestore.register(types)
    return typestore


def typestore_for(ros: int) -> Any:
    """ROS 1 (Noetic) or ROS 2 (Humble) typestore with the custom types registered."""
    if ros not in (1, 2):
        raise HardwareError(f"lab.bag: ros must be 1 or 2, got {ros!r}")
    return register_types(get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE))


def quaternion_matrix(x: float, y: float, z: float, w: float) -> NDArray[np.float64]:
    """Rotation matrix of a unit quaternion (x, y, z, w) (normalised first)."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0:
        raise HardwareError("lab.bag: zero quaternion in a message")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def message_transform(translation: Any, rotation: Any) -> NDArray[np.float64]:
    """4×4 T from a geometry_msgs Point/Vector3 and Quaternion."""
    r = quaternion_matrix(rotation.x, rotation.y, rotation.z, rotation.w)
    return transform(r, [translation.x, translation.y, translation.z])


def _stamp(header: Any) -> float:
    return float(header.stamp.sec) + 1e-9 * float(header.stamp.nanosec)


@dataclass(frozen=True)
class BagSettings:
    """`[lab.bag]` of the lab TOML (docs/hardware.md)."""

    path: str = ""
    topic: str = "/ar_pose_marker"
    robot: int | str = 4
    reference: int | str | None = 0
    master_in_plate: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    bundle_in_robot: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)


class BagPoseSource:
    """All tracker readings of one topic, in time order; `latest()` replays them one by one
    and `at(t)` gives the last reading at or before t. `raw[i]` is the message's T_F_T.

    Supported message types on the chosen topic:

    - ``ar_track_alvar_msgs/AlvarMarkers``: each marker's ``pose`` (PoseStamped in the
      camera frame); `robot` is the robot bundle's marker id and `reference` the master
      tag's id;
    - ``tf2_msgs/TFMessage``: transforms parent → child; `robot` and `reference` are child
      frame names (e.g. "ar_marker_4", "ar_marker_0");
    - ``geometry_msgs/PoseStamped``: the robot bundle's pose; `reference` must be None.

    Frames as in `aruco.ArucoPoseSource`: the message gives T_F_T (robot bundle T in the
    message frame F) and, for Alvar/TF with a `reference`, T_F_M (master tag). Then

        T_P_R = T_P_M · T_F_M⁻¹ · T_F_T · T_R_T⁻¹,

    with T_P_M = `master_in_plate` and T_R_T = `bundle_in_robot`. With `reference = None`
    the message frame F is taken to be the master-tag frame M (T_F_M = I); zero offsets then
    make the messages' own frame the plate frame. The camera is assumed fixed: a message
    without the reference reuses the last T_F_M and the reading is DEGRADED.
    """

    def __init__(self, settings: BagSettings) -> None:
        self.settings = settings
        self._t_p_m = planar_transform(*settings.master_in_plate)
        self._t_t_r = invert(planar_transform(*settings.bundle_in_robot))
        self._t_f_m: NDArray[np.float64] | None = None if settings.reference is not None \
            else np.eye(4)
        self.readings: list[PoseReading] = []
        self.raw: list[NDArray[np.float64]] = []
        self._read(Path(settings.path))
        self._times = [r.timestamp for r in self.readings]
        self._next = 0

    def _read(self, path: Path) -> None:
        s = self.settings
        if not path.exists():
            raise HardwareError(f"lab.bag.path: no such bag {path}")
        try:
            with AnyReader([path], default_typestore=typestore_for(2)) as reader:
                conns = [c for c in reader.connections if c.topic == s.topic]
                if not conns:
                    topics = sorted({c.topic for c in reader.connections})
                    raise HardwareError(f"{path}: lab.bag.topic {s.topic!r} not in the bag "
                                        f"(topics: {', '.join(topics)})")
                for conn, _, data in reader.messages(connections=conns):
                    msg = reader.deserialize(data, conn.msgtype)
                    self._add(conn.msgtype, msg, path)
        except HardwareError:
            raise
        except Exception as exc:  # rosbags raises several unrelated error types
            raise HardwareError(f"{path}: cannot read bag ({type(exc).__name__}: {exc})") from None

    def _pairs(self, msgtype: str, msg: Any, path: Path) -> list[tuple[Any, float, NDArray]]:
        """(key, stamp, T_F_X) for every pose in one message."""
        if msgtype == ALVAR_MARKERS:
            return [(int(m.id), _stamp(m.pose.header),
                     message_transform(m.pose.pose.position, m.pose.pose.orientation))
                    for m in msg.markers]
        if msgtype == TF_MESSAGE:
            return [(t.child_frame_id, _stamp(t.header),
                     message_transform(t.transform.translation, t.transform.rotation))
                    for t in msg.transforms]
        if msgtype == POSE_STAMPED:
            if self.settings.reference is not None:
                raise HardwareError(f"{path}: lab.bag.reference must be unset for "
                                    "geometry_msgs/PoseStamped")
            return [(self.settings.robot, _stamp(msg.header),
                     message_transform(msg.pose.position, msg.pose.orientation))]
        raise HardwareError(f"{path}: topic {self.settings.topic!r} has type {msgtype}, "
                            f"expected {ALVAR_MARKERS}, {TF_MESSAGE} or {POSE_STAMPED}")

    def _add(self, msgtype: str, msg: Any, path: Path) -> None:
        pairs = self._pairs(msgtype, msg, path)
        ref = self.settings.reference
        fresh = False
        for key, _, t in pairs:
            if ref is not None and key == ref:
                self._t_f_m, fresh = t, True
        for key, stamp, t_f_t in pairs:
            if key != self.settings.robot:
                continue
            if self._t_f_m is None:
                self.readings.append(PoseReading(np.full(3, np.nan), stamp, PoseQuality.LOST))
            else:
                t_p_r = self._t_p_m @ invert(self._t_f_m) @ t_f_t @ self._t_t_r
                quality = PoseQuality.GOOD if fresh or ref is None else PoseQuality.DEGRADED
                self.readings.append(PoseReading(planar_pose(t_p_r), stamp, quality,
                                                 {"robot_z": float(t_p_r[2, 3])}))
            self.raw.append(t_f_t)

    def __len__(self) -> int:
        return len(self.readings)

    def latest(self) -> PoseReading:
        if self._next >= len(self.readings):
            raise HardwareError(f"{self.settings.path}: no more poses on {self.settings.topic}")
        self._next += 1
        return self.readings[self._next - 1]

    def at(self, t: float) -> PoseReading:
        """The last reading with timestamp ≤ t (LOST before the first one)."""
        i = bisect.bisect_right(self._times, t)
        return self.readings[i - 1] if i else PoseReading(np.full(3, np.nan), t,
                                                           PoseQuality.LOST)

    def poses(self) -> NDArray[np.float64]:
        return np.array([r.pose for r in self.readings]).reshape(-1, 3)

    @property
    def timestamps(self) -> Sequence[float]:
        return self._times
