"""A run as a ROS 2 bag (rosbag2, MCAP storage) of standard messages, written with rosbags.

`write_bag` takes neutral arrays (`BagRun`, `GridFrame`: the measurements, the grids along
the way, the plates) and writes the topics of docs/ros.md in time order: TF (map → plate and
base_link → sensor static, map → base_link per measurement), the estimated and true poses
and paths, the raw records and detected distances as Float32MultiArray, the occupancy grids
and the plates, frontiers, goal and echo circles as MarkerArray. `occupancy_values` is the
grid rule: cell value round(100·p), −1 where p is exactly the prior 0.5.
"""

from __future__ import annotations

import math
import struct
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import DatasetError
from ugw_slam.sensing.observation import EchoObservation

FloatArray = NDArray[np.float64]

#: the frames of every bag (docs/ros.md)
MAP, PLATE, BASE_LINK, SENSOR = "map", "plate", "base_link", "sensor"
#: rosbag2 metadata version 8 (Iron; Jazzy reads it too) and the message definitions of
#: Humble (rosbags' typestore name)
BAG_VERSION: Literal[8] = 8
STORE = "ros2_humble"
#: the prior of every grid: a cell still at this value is unknown (−1)
PRIOR = 0.5

#: topic → message type, in the order of docs/ros.md
TOPICS: dict[str, str] = {
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/estimate/pose": "geometry_msgs/msg/PoseStamped",
    "/estimate/path": "nav_msgs/msg/Path",
    "/estimate/final_path": "nav_msgs/msg/Path",
    "/truth/pose": "geometry_msgs/msg/PoseStamped",
    "/truth/path": "nav_msgs/msg/Path",
    "/record": "std_msgs/msg/Float32MultiArray",
    "/echoes": "std_msgs/msg/Float32MultiArray",
    "/echoes/circles": "visualization_msgs/msg/MarkerArray",
    "/map": "nav_msgs/msg/OccupancyGrid",
    "/plate/true": "visualization_msgs/msg/MarkerArray",
    "/plate/estimate": "visualization_msgs/msg/MarkerArray",
    "/frontiers": "visualization_msgs/msg/MarkerArray",
    "/goal": "visualization_msgs/msg/MarkerArray",
}
_LATCHED_TOPICS = {"/tf_static", "/map", "/plate/true"}

#: RGBA colours of the markers
_COLOURS = {"plate_true": (0.1, 0.7, 0.2, 1.0), "plate_estimate": (1.0, 0.55, 0.0, 1.0),
            "valid": (0.1, 0.4, 1.0, 1.0), "invalid": (0.6, 0.6, 0.6, 1.0),
            "goal": (0.9, 0.1, 0.1, 1.0), "echo": (0.0, 0.8, 0.9, 0.9),
            "further": (0.8, 0.2, 0.8, 0.6)}
#: points of an echo circle
CIRCLE_POINTS = 72
#: records read from `BagRun.records` at a time
RECORD_BLOCK = 64


def occupancy_values(probability: ArrayLike) -> NDArray[np.int8]:
    """The grid value p (0 in-plate, 0.5 unknown, 1 outside) as OccupancyGrid cells:
    round(100·p) in 0–100, and −1 where p is exactly PRIOR (never moved from the prior)."""
    p = np.asarray(probability, dtype=float)
    out = np.clip(np.rint(100.0 * p), 0, 100).astype(np.int8)
    out[p == PRIOR] = -1
    return np.asarray(out, dtype=np.int8)


def echo_row(obs: EchoObservation | None, n: int) -> FloatArray:
    """The detected distances of one measurement as the /echoes row: the first `n` of
    `EchoObservation.echoes`, NaN after them (NaN throughout for none)."""
    row = np.full(n, np.nan)
    found = () if obs is None else obs.echoes[:n]
    row[:len(found)] = found
    return row


@dataclass(frozen=True)
class GridFrame:
    """One grid, map frame, with what the planner held with it (None: nothing).

    `values` (ny, nx) int8 as `occupancy_values`; cell (i, j) has its centre at
    origin + ((j + ½)·cell, (i + ½)·cell). `frontiers` (K, 2) m with `frontier_valid` (K,)
    (None: no planner, and then neither frontiers nor goal are written), `goal` (2,) m,
    `plate_estimate` (4, 2) corners m."""

    stamp: float
    origin: tuple[float, float]
    cell: float
    values: NDArray[np.int8]
    frontiers: FloatArray | None = None
    frontier_valid: NDArray[np.bool_] | None = None
    goal: FloatArray | None = None
    plate_estimate: FloatArray | None = None


@dataclass
class BagRun:
    """The measurements of a run (map frame, N rows) and what goes with them.

    `pose` (N, 3) estimated robot poses (x, y [m], yaw [rad]); `records` (N, S) any
    row-sliceable array (an h5py dataset is read RECORD_BLOCK rows at a time), sampled at
    `sampling_rate` [Hz]; `echoes` (N, K) m, first echo then further echoes, NaN where none;
    `grids` in time order; `true_sensor_xy` (N, 2) m when known; `plate_true` (4, 2) corners
    when known, its first corner and first edge also place the `plate` frame; `final_time`,
    `final_pose` the run's final trajectory (trajectory.tum) when it has one."""

    time: FloatArray
    pose: FloatArray
    sensor_offset: FloatArray
    records: Any
    sampling_rate: float
    echoes: FloatArray
    grids: Iterable[GridFrame]
    true_sensor_xy: FloatArray | None = None
    plate_true: FloatArray | None = None
    final_time: FloatArray | None = None
    final_pose: FloatArray | None = None


@dataclass
class TopicSummary:
    """One topic of a written bag: its type, message count and header frame id ("" for a
    message without a header; "parent>child" pairs, space-separated, for TF)."""

    msgtype: str
    count: int
    frame_id: str


def record_label(sampling_rate: float) -> str:
    """The layout label of a record: 'samples@1250000Hz'."""
    return f"samples@{sampling_rate:.15g}Hz"


def _nanoseconds(t: float) -> int:
    return int(round(t * 1e9))


class _Messages:
    """Builds the messages from one rosbags typestore."""

    def __init__(self) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.store = get_typestore(Stores(STORE))
        self.t = self.store.types

    def header(self, t: float, frame: str) -> Any:
        ns = _nanoseconds(t)
        stamp = self.t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        return self.t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def point(self, x: float, y: float) -> Any:
        return self.t["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0)

    def points(self, xy: FloatArray) -> list[Any]:
        point = self.t["geometry_msgs/msg/Point"]
        return [point(x=x, y=y, z=0.0) for x, y in np.asarray(xy, dtype=float).tolist()]

    def quaternion(self, yaw: float) -> Any:
        return self.t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                      w=math.cos(yaw / 2))

    def pose(self, x: float, y: float, yaw: float) -> Any:
        return self.t["geometry_msgs/msg/Pose"](position=self.point(x, y),
                                                orientation=self.quaternion(yaw))

    def pose_stamped(self, t: float, x: float, y: float, yaw: float) -> Any:
        return self.t["geometry_msgs/msg/PoseStamped"](header=self.header(t, MAP),
                                                       pose=self.pose(x, y, yaw))

    def path(self, t: float, stamps: FloatArray, poses: FloatArray) -> Any:
        return self.t["nav_msgs/msg/Path"](header=self.header(t, MAP), poses=[
            self.pose_stamped(s, *p) for s, p in zip(stamps, poses, strict=True)])

    def transform(self, t: float, parent: str, child: str, x: float, y: float,
                  yaw: float) -> Any:
        v = self.t["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=0.0)
        tr = self.t["geometry_msgs/msg/Transform"](translation=v, rotation=self.quaternion(yaw))
        return self.t["geometry_msgs/msg/TransformStamped"](
            header=self.header(t, parent), child_frame_id=child, transform=tr)

    def tf(self, transforms: list[Any]) -> Any:
        return self.t["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def floats(self, values: ArrayLike, label: str) -> Any:
        data = np.ascontiguousarray(values, dtype=np.float32).ravel()
        dim = self.t["std_msgs/msg/MultiArrayDimension"](label=label, size=data.size,
                                                         stride=data.size)
        layout = self.t["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0)
        return self.t["std_msgs/msg/Float32MultiArray"](layout=layout, data=data)

    def grid(self, g: GridFrame) -> Any:
        ny, nx = g.values.shape
        info = self.t["nav_msgs/msg/MapMetaData"](
            map_load_time=self.header(g.stamp, MAP).stamp, resolution=float(g.cell),
            width=nx, height=ny, origin=self.pose(g.origin[0], g.origin[1], 0.0))
        return self.t["nav_msgs/msg/OccupancyGrid"](
            header=self.header(g.stamp, MAP), info=info,
            data=np.ascontiguousarray(g.values, dtype=np.int8).ravel())

    def marker(self, t: float, ns: str, kind: str, points: FloatArray | None = None,
               colour: str = "", scale: float = 0.01, centre: ArrayLike = (0.0, 0.0)
               ) -> Any:
        """One marker in the map frame: kind LINE_STRIP, POINTS or SPHERE (ADD), or DELETE
        (`points` None) to remove the marker of `ns` shown before."""
        m: Any = self.t["visualization_msgs/msg/Marker"]
        t_ = self.t
        r, g, b, a = _COLOURS.get(colour, (0.0, 0.0, 0.0, 0.0))
        rgba = t_["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=a)
        cx, cy = np.asarray(centre, dtype=float)
        return m(header=self.header(t, MAP), ns=ns, id=0, type=getattr(m, kind),
                 action=m.DELETE if points is None else m.ADD, pose=self.pose(cx, cy, 0.0),
                 scale=t_["geometry_msgs/msg/Vector3"](x=scale, y=scale, z=scale), color=rgba,
                 lifetime=t_["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
                 frame_locked=False,
                 points=[] if points is None else self.points(points),
                 colors=[], texture_resource="",
                 texture=t_["sensor_msgs/msg/CompressedImage"](
                     header=self.header(t, ""), format="", data=np.zeros(0, np.uint8)),
                 uv_coordinates=[], text="", mesh_resource="",
                 mesh_file=t_["visualization_msgs/msg/MeshFile"](filename="",
                                                                 data=np.zeros(0, np.uint8)),
                 mesh_use_embedded_materials=False)

    def markers(self, items: list[Any]) -> Any:
        return self.t["visualization_msgs/msg/MarkerArray"](markers=items)


def _polygon(corners: FloatArray) -> FloatArray:
    c = np.asarray(corners, dtype=float)
    return np.vstack([c, c[:1]])


def _circle(radius: float) -> FloatArray:
    a = np.linspace(0.0, 2 * np.pi, CIRCLE_POINTS + 1)
    return np.asarray(radius * np.column_stack([np.cos(a), np.sin(a)]), dtype=float)


def plate_frame(corners: FloatArray | None) -> tuple[float, float, float]:
    """map → plate: (x, y, yaw) of the plate's first corner with x along its first edge;
    the identity when the plate is not known."""
    if corners is None:
        return 0.0, 0.0, 0.0
    c = np.asarray(corners, dtype=float)
    d = c[1] - c[0]
    return float(c[0, 0]), float(c[0, 1]), float(math.atan2(d[1], d[0]))


def _latched() -> list[Any]:
    """QoS of the topics a late subscriber needs at once (/tf_static, /map, /plate/true):
    reliable, transient local, depth 1."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    zero = QosTime(0, 0)
    return [Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE,
                QosDurability.TRANSIENT_LOCAL, zero, zero, QosLiveliness.AUTOMATIC, zero,
                False)]


class _Bag:
    """The open writer (MCAP, zstd chunks), its connections and the per-topic counts."""

    def __init__(self, path: Path) -> None:
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

        self.writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.msgs = _Messages()
        self.connections: dict[str, Any] = {}
        self.counts: Counter[str] = Counter()
        self.frames: dict[str, str] = {}

    def write(self, topic: str, t: float, msg: Any, frame: str = "") -> None:
        self.write_raw(topic, t, bytes(self.msgs.store.serialize_cdr(msg, TOPICS[topic])),
                       frame)

    def write_raw(self, topic: str, t: float, data: bytes, frame: str) -> None:
        """Write a message already serialized (CDR) at time t [s]."""
        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(
                topic, TOPICS[topic], typestore=self.msgs.store,
                offered_qos_profiles=_latched() if topic in _LATCHED_TOPICS else [])
        self.writer.write(self.connections[topic], _nanoseconds(t), data)
        self.counts[topic] += 1
        self.frames[topic] = frame


class _GrowingPath:
    """The CDR bytes of the paths of the first k poses, k = 1 … N, without serializing each
    anew (that is O(N²) pose serializations): CDR lays a path's poses out one after the
    other, so a k-pose path is an empty path's bytes with the count k, then the first k
    poses of the whole path's bytes; every pose after the first has the same size (its
    frame id is always "map" and it starts 8-aligned)."""

    def __init__(self, msgs: _Messages, stamps: FloatArray, poses: FloatArray) -> None:
        self.msgs = msgs
        empty, one, full = (self._cdr(0.0, stamps[:k], poses[:k]) for k in (0, 1, len(poses)))
        self.first = len(one) - len(empty)
        self.step = (len(full) - len(one)) // max(len(poses) - 1, 1)
        assert len(full) == len(one) + self.step * (len(poses) - 1)
        self.body = full[len(empty):]

    def _cdr(self, t: float, stamps: FloatArray, poses: FloatArray) -> bytes:
        return bytes(self.msgs.store.serialize_cdr(self.msgs.path(t, stamps, poses),
                                                   TOPICS["/estimate/path"]))

    def __call__(self, k: int, t: float) -> bytes:
        """The path of the first k ≥ 1 poses, its header stamped t [s]."""
        head = self._cdr(t, np.zeros(0), np.zeros((0, 3)))
        return (head[:-4] + struct.pack("<I", k)
                + self.body[:self.first + self.step * (k - 1)])


def _grids_until(grids: Iterator[GridFrame], pending: list[GridFrame], t: float
                 ) -> Iterator[GridFrame]:
    """The grids of `grids` stamped at or before `t` (`pending` holds the one read ahead)."""
    while True:
        if not pending:
            nxt = next(grids, None)
            if nxt is None:
                return
            pending.append(nxt)
        if pending[0].stamp > t:
            return
        yield pending.pop()


def _checked(run: BagRun) -> int:
    n = len(run.time)
    shapes = {"pose": (np.shape(run.pose), (n, 3)),
              "echoes": (np.shape(run.echoes)[:1], (n,)),
              "records": (tuple(np.shape(run.records)[:1]), (n,))}
    if run.true_sensor_xy is not None:
        shapes["true_sensor_xy"] = (np.shape(run.true_sensor_xy), (n, 2))
    for name, (got, want) in shapes.items():
        if tuple(got) != want:
            raise DatasetError(f"bag export: {name} has shape {got}, expected {want}")
    if n == 0:
        raise DatasetError("bag export: the run has no measurement")
    return n


def write_bag(run: BagRun, path: str | Path) -> dict[str, TopicSummary]:
    """Write `run` as a rosbag2 folder at `path` (which must not exist; docs/ros.md) and
    return each topic's type, message count and frame id."""
    n = _checked(run)
    bag = _Bag(Path(path))
    m = bag.msgs
    stamps, pose = np.asarray(run.time, dtype=float), np.asarray(run.pose, dtype=float)
    offset = np.asarray(run.sensor_offset, dtype=float)
    label = record_label(run.sampling_rate)
    grids, pending = iter(run.grids), list[GridFrame]()
    est_path = _GrowingPath(m, stamps, pose)
    true_xy = None if run.true_sensor_xy is None else np.asarray(run.true_sensor_xy, float)
    true_path = None if true_xy is None else _GrowingPath(
        m, stamps, np.column_stack([true_xy, np.zeros(n)]))
    with bag.writer:
        t0 = float(stamps[0])
        bag.write("/tf_static", t0, m.tf([
            m.transform(t0, MAP, PLATE, *plate_frame(run.plate_true)),
            m.transform(t0, BASE_LINK, SENSOR, float(offset[0]), float(offset[1]), 0.0)]),
            f"{MAP}>{PLATE} {BASE_LINK}>{SENSOR}")
        if run.plate_true is not None:
            bag.write("/plate/true", t0, m.markers([m.marker(
                t0, "plate_true", "LINE_STRIP", _polygon(run.plate_true), "plate_true")]), MAP)
        for k in range(n):
            tk, (x, y, yaw) = float(stamps[k]), pose[k]
            bag.write("/tf", tk, m.tf([m.transform(tk, MAP, BASE_LINK, x, y, yaw)]),
                      f"{MAP}>{BASE_LINK}")
            bag.write("/estimate/pose", tk, m.pose_stamped(tk, x, y, yaw), MAP)
            bag.write_raw("/estimate/path", tk, est_path(k + 1, tk), MAP)
            if true_xy is not None and true_path is not None:
                bag.write("/truth/pose", tk, m.pose_stamped(tk, true_xy[k, 0], true_xy[k, 1], 0.0),
                          MAP)
                bag.write_raw("/truth/path", tk, true_path(k + 1, tk), MAP)
            if k % RECORD_BLOCK == 0:   # read the records a block at a time
                records = np.asarray(run.records[k:k + RECORD_BLOCK], dtype=np.float32)
            bag.write("/record", tk, m.floats(records[k % RECORD_BLOCK], label))
            echoes = np.asarray(run.echoes[k], dtype=float).ravel()
            echoes = echoes[np.isfinite(echoes)]
            bag.write("/echoes", tk, m.floats(echoes, "distance_m"))
            sensor = pose[k, :2] + _rotate(yaw, offset)
            bag.write("/echoes/circles", tk, m.markers([
                _circle_marker(m, tk, ns, echoes[i] if i < echoes.size else None, sensor)
                for i, ns in enumerate(("first_echo", "further_echo"))]), MAP)
            for g in _grids_until(grids, pending, tk):
                _write_grid(bag, g)
        for g in _grids_until(grids, pending, math.inf):
            _write_grid(bag, g)
        if run.final_pose is not None and run.final_time is not None and len(run.final_pose):
            tf = float(max(stamps[-1], run.final_time[-1]))
            bag.write("/estimate/final_path", tf, m.path(tf, np.asarray(run.final_time),
                                                         np.asarray(run.final_pose)), MAP)
    return {topic: TopicSummary(TOPICS[topic], bag.counts[topic], bag.frames[topic])
            for topic in TOPICS if bag.counts[topic]}


def _rotate(yaw: float, v: FloatArray) -> FloatArray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def _circle_marker(m: _Messages, t: float, ns: str, radius: float | None,
                   centre: FloatArray) -> Any:
    if radius is None:
        return m.marker(t, ns, "LINE_STRIP")
    return m.marker(t, ns, "LINE_STRIP", _circle(float(radius)),
                    "echo" if ns == "first_echo" else "further", 0.005, centre)


def _write_grid(bag: _Bag, g: GridFrame) -> None:
    """/map and, at the same stamp, the plate estimate, the frontiers and the goal."""
    m, t = bag.msgs, g.stamp
    bag.write("/map", t, m.grid(g), MAP)
    bag.write("/plate/estimate", t, m.markers([
        m.marker(t, "plate_estimate", "LINE_STRIP") if g.plate_estimate is None else
        m.marker(t, "plate_estimate", "LINE_STRIP", _polygon(g.plate_estimate),
                 "plate_estimate")]), MAP)
    if g.frontiers is None:   # no planner (a processed dataset)
        return
    xy = np.asarray(g.frontiers, dtype=float).reshape(-1, 2)
    valid = (np.ones(len(xy), bool) if g.frontier_valid is None
             else np.asarray(g.frontier_valid, dtype=bool))
    bag.write("/frontiers", t, m.markers([
        m.marker(t, ns, "POINTS", xy[keep], ns, 0.02) if keep.any()
        else m.marker(t, ns, "POINTS")
        for ns, keep in (("valid", valid), ("invalid", ~valid))]), MAP)
    bag.write("/goal", t, m.markers([
        m.marker(t, "goal", "SPHERE") if g.goal is None else
        m.marker(t, "goal", "SPHERE", np.zeros((0, 2)), "goal", 0.05, g.goal)]), MAP)
