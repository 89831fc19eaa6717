"""`ugw dispersion` and `ugw echo` end to end: exit codes, result.json numbers, files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from explorer.cli.main import main


def _result(out: Path) -> dict:
    return json.loads((out / "result.json").read_text())


def test_dispersion_writes_curves_and_sanity_values(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "disp"
    assert main(["dispersion", "--points", "60", "--out", str(out)]) == 0
    res = _result(out)
    assert res["modes"]["A0"]["phase_velocity_m_s"] == pytest.approx(2017.0, rel=5e-3)
    assert res["modes"]["A0"]["group_velocity_m_s"] == pytest.approx(3043.0, rel=5e-3)
    assert res["modes"]["S0"]["phase_velocity_m_s"] == pytest.approx(5401.0, rel=5e-3)
    assert res["modes"]["S0"]["group_velocity_m_s"] == pytest.approx(5357.0, rel=5e-3)
    assert res["s0_ghost_ratio"] == pytest.approx(0.57, abs=0.01)
    for name in ("dispersion.png", "dispersion.csv", "config.toml"):
        assert (out / name).stat().st_size > 0
    lines = (out / "dispersion.csv").read_text().splitlines()
    assert lines[0].startswith("frequency_hz,fd_mhz_mm,A0_phase_m_s") and len(lines) == 61
    assert "A0 2017/3043" in capsys.readouterr().out


@pytest.mark.parametrize("fs", ["1.25e6", "500e3"])
def test_echo_detects_the_nearest_edge(tmp_path: Path, fs: str) -> None:
    out = tmp_path / f"echo-{fs}"
    assert main(["echo", "--position", "0.28,0.5", "--fs", fs, "--seed", "3",
                 "--out", str(out)]) == 0
    res = _result(out)
    assert res["true_nearest_edge_m"] == pytest.approx(0.28)
    assert res["first_echo_m"] == pytest.approx(0.28, abs=0.01)
    assert res["error_m"] <= 0.01 and res["detector"] == "pursuit"
    assert set(res["detections_m"]) == {"pursuit", "prominence"}
    assert (out / "echo.png").stat().st_size > 0


def test_echo_on_a_rotated_plate(tmp_path: Path) -> None:
    out = tmp_path / "rot"
    assert main(["echo", "--plate", "2.0x1.2:20:0.5,0.3", "--position", "1.0,0.35",
                 "--out", str(out)]) == 0
    res = _result(out)
    assert res["true_nearest_edge_m"] == pytest.approx(0.35)
    assert res["first_echo_m"] == pytest.approx(0.35, abs=0.01)


@pytest.mark.parametrize("argv, message", [
    (["echo", "--position", "3,3"], "not inside"),
    (["echo", "--position", "abc"], "X,Y"),
    (["echo", "--plate", "1x"], "WxH"),
])
def test_echo_errors_are_one_line_exit_1(tmp_path: Path, capsys: pytest.CaptureFixture,
                                         argv: list[str], message: str) -> None:
    assert main(argv + ["--out", str(tmp_path / "bad")]) == 1
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
