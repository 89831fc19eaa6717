"""Lab TOML: adapter choice per role and typed adapter settings."""

from __future__ import annotations

from pathlib import Path

import pytest

from ugw_slam.core.errors import ConfigError
from ugw_slam.io.adapters.lab import LabSettings
from ugw_slam.io.adapters.manual import ManualSettings

LAB = """
[lab]
acquisition = "nidaq"
pose = "aruco"
robot = "manual"

[lab.nidaq]
device = "Dev2"
ai_rate = 400000.0
record_length = 640

[lab.aruco]
camera = 0
camera_matrix = [[900.0, 0.0, 640.0], [0.0, 900.0, 360.0], [0.0, 0.0, 1.0]]
master_in_plate = [-0.3, 0.1, 0.0, 0.0]

[lab.aruco.reference]
ids = [10, 11, 12, 13]
size = 0.08
centers = [[0.0, 0.0], [0.2, 0.0], [0.2, 0.2], [0.0, 0.2]]
master_id = 10

[lab.manual]
tolerance = 0.03
"""


def test_lab_toml(tmp_path: Path) -> None:
    path = tmp_path / "lab.toml"
    path.write_text(LAB)
    lab = LabSettings.from_toml(path)
    assert (lab.acquisition, lab.pose, lab.robot) == ("nidaq", "aruco", "manual")
    assert lab.settings("manual", ManualSettings).tolerance == 0.03
    assert lab.tables["aruco"]["camera"] == 0
    nidaq = pytest.importorskip("ugw_slam.io.adapters.nidaq")
    s = lab.settings("nidaq", nidaq.NidaqSettings)
    assert (s.device, s.ai_rate, s.record_length, s.trigger_source) == \
        ("Dev2", 400e3, 640, "/Dev2/ai/StartTrigger")
    aruco = pytest.importorskip("ugw_slam.io.adapters.aruco")
    a = lab.settings("aruco", aruco.ArucoSettings, exclude=("camera", "images"))
    assert a.reference.ids == (10, 11, 12, 13) and a.reference.centers[1] == (0.2, 0.0)
    assert a.camera_matrix[0] == (900.0, 0.0, 640.0) and a.master_in_plate[0] == -0.3


def test_lab_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="lab.pose: must be one of simulated, aruco, bag"):
        LabSettings.from_dict({"lab": {"pose": "vicon"}})
    with pytest.raises(ConfigError, match="lab.camera: unknown key"):
        LabSettings.from_dict({"lab": {"camera": {}}})
    lab = LabSettings.from_dict({"lab": {"manual": {"tolrance": 0.1}}})
    with pytest.raises(ConfigError, match=r"lab.manual.tolrance: unknown key"):
        lab.settings("manual", ManualSettings)
    with pytest.raises(ConfigError, match="tolerance and poll_period must be positive"):
        LabSettings.from_dict({"lab": {"manual": {"tolerance": -1.0}}}).settings(
            "manual", ManualSettings)
    bad = tmp_path / "bad.toml"
    bad.write_text("[lab\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        LabSettings.from_toml(bad)
