"""`ugw explore`: files, summary, flags, errors."""

import json

import pytest

from explorer.cli.main import main


def test_explore_writes_results_and_figures(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["explore", "--plate", "0.8x0.6:10:0.2,0.1", "--start", "0.3,0.3",
                 "--strategy", "closest", "--seed", "3", "--out", str(out)])
    assert code == 0
    data = json.loads((out / "result.json").read_text())
    assert data["strategy"] == "closest" and data["seed"] == 3
    assert data["stopped_because"] == "no_valid_frontier"
    assert data["coverage"] >= 0.8 and data["min_edge_distance_m"] >= 0.1
    assert len(data["trace"]["sensor_xy"]) == data["steps"]
    # world frame: the plate corner is at (0.2, 0.1), rotated by 10°
    assert data["plate_true"]["corners"][0] == pytest.approx([0.2, 0.1])
    assert (out / "config.toml").is_file() and (out / "exploration.gif").stat().st_size > 0
    assert len(list(out.glob("snapshot_step*.png"))) >= 2
    text = capsys.readouterr().out
    assert "coverage" in text and "stopped: no_valid_frontier" in text


def test_usage_and_backend_errors(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["explore", "--plate", "1x", "--out", str(tmp_path)])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["explore", "--backend", "tracker", "--out", str(tmp_path / "b")])
    assert exc.value.code == 2
    code = main(["explore", "--start", "5,5", "--out", str(tmp_path / "c")])
    assert code == 1
    assert "explorer.start" in capsys.readouterr().err
