"""The `ugw` dispatcher: negative coordinate lists reach their option."""

import pytest

from explorer.cli.main import glue_negative_values, main


@pytest.mark.parametrize(("argv", "expected"), [
    (["explore", "--start", "-1,0.2"], ["explore", "--start=-1,0.2"]),
    (["explore", "--start", "0.2,-0.1"], ["explore", "--start", "0.2,-0.1"]),
    (["echo", "--position", "-.5,-2e-1"], ["echo", "--position=-.5,-2e-1"]),
    (["explore", "--no-progress", "--seed", "3"], ["explore", "--no-progress", "--seed", "3"]),
    (["explore", "--start=-1,0.2"], ["explore", "--start=-1,0.2"]),
    (["explore", "--out", "-x"], ["explore", "--out", "-x"]),
])
def test_glue_negative_values(argv: list[str], expected: list[str]) -> None:
    assert glue_negative_values(argv) == expected


def test_a_negative_start_is_checked_against_the_plate(capsys: pytest.CaptureFixture[str],
                                                       tmp_path) -> None:  # noqa: ANN001
    assert main(["explore", "--start", "-0.1,0.2", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["ugw explore: error: explorer.start_x/start_y: the start (-0.1, 0.2) m is off "
                   "the plate; it must be at least the safety margin 0.137 m from every edge "
                   "of the 1.7 × 1 m plate"]
