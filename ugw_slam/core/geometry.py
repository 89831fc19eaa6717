"""Plane geometry shared by every layer: edges as (r, θ) lines, convex plates, poses.

Conventions: a line (r, θ) has the **outward** unit normal n = (cos θ, sin θ);
the plate side is p·n ≤ r and the distance from an interior point p to the edge is
r − p·n ≥ 0 (eq. 3.3 with a sign). A plate is a convex polygon with counter-clockwise
corners; a rectangle is the special case with normals θ0 + kπ/2.
A pose is (x, y, yaw) of the robot's rotation centre; the sensor sits at a fixed offset in
the robot frame. docs/dataset-format.md ("Frames and conventions") states them all.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ugw_slam.core.errors import GeometryError

FloatArray = NDArray[np.float64]


def _real(value: ArrayLike, name: str) -> FloatArray:
    """`value` as a float array; GeometryError naming `name` if it is not real numbers."""
    try:
        if np.iscomplexobj(value):
            raise TypeError
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):  # strings, None, ragged lists, complex numbers
        raise GeometryError(f"{name}: expected real numbers, got {_short(value)}") from None


def _short(value: object, limit: int = 60) -> str:
    text = repr(value).replace("\n", " ")
    return text if len(text) <= limit else text[:limit - 3] + "..."


def wrap_angle(a: ArrayLike) -> FloatArray | float:
    """Wrap angles to [-π, π)."""
    out = (_real(a, "angle") + np.pi) % (2.0 * np.pi) - np.pi
    return float(out) if out.ndim == 0 else out


def as_points(points: ArrayLike, name: str = "points") -> FloatArray:
    """Validate and return an (N, 2) float array (a single (2,) point becomes (1, 2))."""
    p = _real(points, name)
    if p.ndim == 1:
        p = p.reshape(1, -1)
    if p.ndim != 2 or p.shape[1] != 2:
        raise GeometryError(f"{name}: expected shape (N, 2), got {np.shape(points)}")
    if not np.all(np.isfinite(p)):
        raise GeometryError(f"{name}: contains NaN or inf")
    return p


def line_distance(points: ArrayLike, r: ArrayLike, theta: ArrayLike) -> FloatArray:
    """Signed distance r − p·n(θ) from points to lines, positive on the plate side.

    Broadcasts points (N, 2) against lines (K,) to (N, K).
    """
    p = as_points(points)
    th = np.atleast_1d(_real(theta, "line θ"))
    rr = np.atleast_1d(_real(r, "line r"))
    if rr.ndim != 1 or th.ndim != 1 or (rr.size != th.size and 1 not in (rr.size, th.size)):
        raise GeometryError(f"lines: r and θ must be 1-D of one length, got shapes {rr.shape} "
                            f"and {th.shape}")
    return rr[None, :] - (p[:, :1] * np.cos(th)[None, :] + p[:, 1:] * np.sin(th)[None, :])


@dataclass(frozen=True)
class Plate:
    """A convex polygonal plate with counter-clockwise corners (world frame)."""

    corners: FloatArray  # (K, 2)

    def __post_init__(self) -> None:
        c = as_points(self.corners, "plate corners")
        if len(c) < 3:
            raise GeometryError(f"plate corners: need at least 3, got {len(c)}")
        with np.errstate(over="ignore", invalid="ignore"):
            e = np.roll(c, -1, axis=0) - c
            cross = (e[:, 0] * np.roll(e, -1, axis=0)[:, 1]
                     - e[:, 1] * np.roll(e, -1, axis=0)[:, 0])
        if not np.all(np.isfinite(cross)):
            raise GeometryError("plate corners: coordinates too large (overflow)")
        if np.any(np.hypot(e[:, 0], e[:, 1]) <= 0.0):
            raise GeometryError("plate corners: repeated corner")
        if not np.all(cross > 0.0):
            raise GeometryError("plate corners: polygon must be convex and counter-clockwise")
        object.__setattr__(self, "corners", c)

    # -- construction ---------------------------------------------------------------
    @classmethod
    def rectangle(cls, width: float, height: float, angle: float = 0.0,
                  origin: ArrayLike = (0.0, 0.0)) -> Plate:
        """W×H rectangle with its bottom-left corner at `origin`, rotated by `angle` [rad]."""
        if not all(np.asarray(v).dtype.kind in "iuf" and np.ndim(v) == 0
                   for v in (width, height, angle)):
            raise GeometryError(f"plate size and angle must be numbers, got {width!r}×{height!r}, "
                                f"{angle!r}")
        if not (np.isfinite(width) and np.isfinite(height) and width > 0 and height > 0):
            raise GeometryError(f"plate size must be positive, got {width}×{height}")
        local = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
        return cls(plate_to_world(local, angle, origin))

    @classmethod
    def from_lines(cls, r: ArrayLike, theta: ArrayLike) -> Plate:
        """Polygon bounded by lines sorted by θ (each consecutive pair intersects)."""
        r = np.asarray(r, dtype=float)
        theta = np.asarray(theta, dtype=float)
        order = np.argsort(np.mod(theta, 2 * np.pi))
        r, theta = r[order], theta[order]
        n = np.stack([np.cos(theta), np.sin(theta)], axis=1)
        corners = []
        for k in range(len(r)):
            j = (k + 1) % len(r)
            a = np.stack([n[k], n[j]])
            if abs(np.linalg.det(a)) < 1e-12:
                raise GeometryError("plate lines: consecutive lines are parallel")
            corners.append(np.linalg.solve(a, [r[k], r[j]]))
        return cls(np.array(corners))

    @classmethod
    def from_spec(cls, spec: str) -> Plate:
        """Parse 'WxH[:angle_deg[:x0,y0]]' (metres, degrees), e.g. '2.0x1.2:15:0.3,0.1'."""
        w, h, angle, x0, y0 = parse_plate_spec(spec)
        return cls.rectangle(w, h, np.deg2rad(angle), (x0, y0))

    # -- queries --------------------------------------------------------------------
    @property
    def lines(self) -> tuple[FloatArray, FloatArray]:
        """(r, θ) of each edge (corner k → k+1), outward normals."""
        c = self.corners
        e = np.roll(c, -1, axis=0) - c
        # outward normal of a CCW edge is (e_y, -e_x); θ in [0, 2π)
        theta = np.mod(np.arctan2(-e[:, 0], e[:, 1]), 2.0 * np.pi)
        r = c[:, 0] * np.cos(theta) + c[:, 1] * np.sin(theta)
        return r, theta

    def edge_distances(self, points: ArrayLike) -> FloatArray:
        """(N, K) signed distances to every edge line, positive inside."""
        r, theta = self.lines
        return line_distance(points, r, theta)

    def signed_distance(self, points: ArrayLike) -> FloatArray:
        """Distance to the nearest edge line, positive inside (exact inside a convex plate)."""
        return self.edge_distances(points).min(axis=1)

    def contains(self, points: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        if not np.all(np.isfinite(margin)):
            raise GeometryError(f"margin must be finite, got {margin!r}")
        return self.signed_distance(points) >= margin

    @property
    def area(self) -> float:
        x, y = self.corners[:, 0], self.corners[:, 1]
        return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax)."""
        lo = self.corners.min(axis=0)
        hi = self.corners.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    def to_json(self) -> dict:
        return {"corners": self.corners.tolist()}


PLATE_SPEC = re.compile(
    r"^\s*(?P<w>[0-9.eE+-]+)\s*[xX]\s*(?P<h>[0-9.eE+-]+)"
    r"(?::(?P<a>[0-9.eE+-]+)(?::(?P<x>[0-9.eE+-]+),(?P<y>[0-9.eE+-]+))?)?\s*$")


def parse_plate_spec(spec: str) -> tuple[float, float, float, float, float]:
    """'WxH[:angle_deg[:x0,y0]]' → (W, H, angle_deg, x0, y0); GeometryError if malformed."""
    if not isinstance(spec, str):
        raise GeometryError(f"plate {spec!r}: expected a string WxH[:angle_deg[:x0,y0]]")
    m = PLATE_SPEC.match(spec)
    err = (f"plate {spec!r}: expected WxH[:angle_deg[:x0,y0]] in metres and degrees, "
           "e.g. 1.7x1.0 or 2.0x1.2:15:0.3,0.1")
    if not m:
        raise GeometryError(err)
    try:
        vals = [float(m.group(k)) if m.group(k) is not None else 0.0 for k in "whaxy"]
    except ValueError:
        raise GeometryError(err) from None
    w, h, a, x0, y0 = vals
    if not all(np.isfinite(vals)) or w <= 0 or h <= 0:
        raise GeometryError(f"plate {spec!r}: width and height must be positive and finite")
    return w, h, a, x0, y0


def rotation(angle: float) -> FloatArray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def plate_to_world(points: ArrayLike, angle: float, origin: ArrayLike) -> FloatArray:
    """Plate-frame points (metres from the bottom-left corner) → world frame."""
    p = as_points(points)
    return p @ rotation(angle).T + as_points(origin, "origin")[0]


def world_to_plate(points: ArrayLike, angle: float, origin: ArrayLike) -> FloatArray:
    p = as_points(points)
    return (p - as_points(origin, "origin")[0]) @ rotation(angle)


def robot_position(sensor_xy: ArrayLike, yaw: float, offset: ArrayLike) -> FloatArray:
    """The robot's position whose sensor (pose ∘ offset, `sensor_position`) is at
    `sensor_xy` (2,) with heading `yaw`."""
    xy, o = _real(sensor_xy, "sensor position"), _real(offset, "sensor offset")
    if xy.shape != (2,) or o.shape != (2,):
        raise GeometryError(f"sensor position and offset must be (2,), got {xy.shape}, "
                            f"{o.shape}")
    c, s = np.cos(yaw), np.sin(yaw)
    return xy - np.array([c * o[0] - s * o[1], s * o[0] + c * o[1]])


def sensor_position(pose: ArrayLike, offset: ArrayLike = (0.0, 0.0)) -> FloatArray:
    """Sensor position(s) = pose ∘ offset; pose (3,) or (N, 3) → (2,) or (N, 2)."""
    x = _real(pose, "pose")
    o = _real(offset, "sensor offset")
    if x.ndim == 0 or x.shape[-1] != 3 or o.shape != (2,):
        raise GeometryError(f"pose must be (..., 3) and offset (2,), got {x.shape}, {o.shape}")
    c, s = np.cos(x[..., 2]), np.sin(x[..., 2])
    return np.stack([x[..., 0] + c * o[0] - s * o[1], x[..., 1] + s * o[0] + c * o[1]], axis=-1)
