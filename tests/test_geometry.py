"""Plate geometry: outward-normal lines, distances, parsing, frames."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ugw_slam.core.errors import GeometryError
from ugw_slam.core.geometry import (
    Plate,
    parse_plate_spec,
    plate_to_world,
    robot_position,
    sensor_position,
    world_to_plate,
)


def test_default_plate_lines_and_distance():
    p = Plate.rectangle(1.7, 1.0)
    r, theta = p.lines
    np.testing.assert_allclose(np.sort(np.mod(theta, 2 * np.pi)),
                               [0, np.pi / 2, np.pi, 3 * np.pi / 2], atol=1e-12)
    # nearest-edge distance min(x, y, w-x, h-y) of thesis section 3.2.1
    pts = np.array([[0.28, 0.5], [0.2, 0.2], [1.6, 0.9], [0.85, 0.5]])
    expected = np.minimum.reduce([pts[:, 0], pts[:, 1], 1.7 - pts[:, 0], 1.0 - pts[:, 1]])
    np.testing.assert_allclose(p.signed_distance(pts), expected, atol=1e-12)
    assert p.area == pytest.approx(1.7)
    assert not p.contains([[1.8, 0.5]])[0]


@settings(max_examples=50, deadline=None)
@given(w=st.floats(0.3, 4.0), h=st.floats(0.3, 4.0), a=st.floats(-180, 180),
       x0=st.floats(-2, 2), y0=st.floats(-2, 2), u=st.floats(0.01, 0.99),
       v=st.floats(0.01, 0.99))
def test_distance_is_frame_invariant(w, h, a, x0, y0, u, v):
    plate = Plate.rectangle(w, h, np.deg2rad(a), (x0, y0))
    local = np.array([[u * w, v * h]])
    world = plate_to_world(local, np.deg2rad(a), (x0, y0))
    d = plate.signed_distance(world)[0]
    assert d == pytest.approx(min(u * w, v * h, w - u * w, h - v * h), abs=1e-9)
    np.testing.assert_allclose(world_to_plate(world, np.deg2rad(a), (x0, y0)), local,
                               atol=1e-9)
    r, th = plate.lines
    np.testing.assert_allclose(Plate.from_lines(r, th).area, w * h, rtol=1e-9)


def test_plate_spec_parsing():
    assert parse_plate_spec("1.7x1.0") == (1.7, 1.0, 0.0, 0.0, 0.0)
    assert parse_plate_spec("2.0x1.2:15:0.3,0.1") == (2.0, 1.2, 15.0, 0.3, 0.1)
    for bad in ["", "1.7", "1.7x", "axb", "1.7x1.0:15:0.3", "-1x2", "0x1", "1x1:nan"]:
        with pytest.raises(GeometryError, match="plate"):
            parse_plate_spec(bad)


def test_invalid_polygons_rejected():
    with pytest.raises(GeometryError, match="counter-clockwise"):
        Plate(np.array([[0, 0], [0, 1], [1, 1], [1, 0]], dtype=float))
    with pytest.raises(GeometryError, match="NaN"):
        Plate(np.array([[0, 0], [1, 0], [np.nan, 1]]))
    with pytest.raises(GeometryError, match="at least 3"):
        Plate(np.array([[0, 0], [1, 0]], dtype=float))


def test_sensor_offset_rotates_with_yaw():
    np.testing.assert_allclose(sensor_position([1.0, 2.0, np.pi / 2], (0.32, 0.0)),
                               [1.0, 2.32], atol=1e-12)
    poses = np.array([[0, 0, 0], [0, 0, np.pi]], dtype=float)
    np.testing.assert_allclose(sensor_position(poses, (0.32, 0.1)),
                               [[0.32, 0.1], [-0.32, -0.1]], atol=1e-12)


def test_robot_position_inverts_the_sensor_offset():
    rng = np.random.default_rng(4)
    for x, y, yaw in rng.uniform([-1, -1, -np.pi], [1, 1, np.pi], (20, 3)):
        s = sensor_position([x, y, yaw], (0.32, -0.05))
        np.testing.assert_allclose(robot_position(s, yaw, (0.32, -0.05)), [x, y], atol=1e-12)
    with pytest.raises(GeometryError, match="must be"):
        robot_position([0.0, 0.0, 0.0], 0.0, (0.32, 0.0))
