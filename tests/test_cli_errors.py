"""The command line under bad input: exactly one line on stderr naming the culprit, no
traceback, exit code 1 (2 for usage errors), for every subcommand."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from corpus import DATASETS, Broken

from explorer.cli.main import SUBCOMMANDS, main

COMMANDS = [name for name, _, _ in SUBCOMMANDS]


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    """Exit code and stderr of `ugw argv` run in this process."""
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    err = capsys.readouterr().err
    return code, err


def _check(code: int, err: str, expected_code: int, *needles: str) -> None:
    lines = err.splitlines()
    assert code == expected_code, err
    assert len(lines) == 1 and err.endswith("\n"), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], lines[0]


def _argv(command: str, tmp_path: Path, *extra: str) -> list[str]:
    """A command line that would start work, plus `extra`; --out in tmp_path."""
    positional = ([str(tmp_path / "absent.h5")] if command in ("process", "calibrate", "export")
                  else [])
    if command == "export":
        positional += ["--to", "bag"]
    return [command, *positional, *extra]


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    (tmp_path / "a_dir").mkdir()
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "latin1.toml").write_bytes(b"[mapping]\nbeta = 0.1 # \xe9\n")
    (tmp_path / "typo.toml").write_text("[mapping]\nbetta = 0.1\n")
    out = tmp_path / "blocked"
    (out / "config.toml").mkdir(parents=True)
    return {"dir": tmp_path / "a_dir", "file": tmp_path / "a_file",
            "latin1": tmp_path / "latin1.toml", "typo": tmp_path / "typo.toml", "blocked": out}


COMMON = [
    # (flags, exit code, text on the stderr line); FILE/DIR/... are replaced from `files`
    (["--config", "MISSING"], 1, "cannot read config file (No such file or directory)"),
    (["--config", "DIR"], 1, "cannot read config file (not a regular file)"),
    (["--config", "LATIN1"], 1, "not UTF-8 text (byte 0xe9"),
    (["--config", "TYPO"], 1, "mapping.betta: unknown key (did you mean beta"),
    (["--seed", "-1"], 1, "seed: must be >= 0, got -1"),
    (["--seed", "abc"], 2, "argument --seed: invalid int value: 'abc'"),
    (["--seed", "1" + "0" * 30], 1, "seed: must be <="),
    (["--out", "FILE/sub"], 1, "cannot create output directory (Not a directory)"),
    (["--out", "FILE"], 1, "--out is a file, not a directory"),
    (["--out", "BLOCKED"], 1, "output folder is not empty (1 entries); choose another --out"),
]


@pytest.mark.parametrize("command", COMMANDS)
@pytest.mark.parametrize(("flags", "code", "needle"), COMMON,
                         ids=[" ".join(c[0]) for c in COMMON])
def test_common_flags(tmp_path: Path, files: dict[str, Path],
                      capsys: pytest.CaptureFixture[str], command: str, flags: list[str],
                      code: int, needle: str) -> None:
    subst = {"MISSING": str(tmp_path / "missing.toml"), "DIR": str(files["dir"]),
             "LATIN1": str(files["latin1"]), "TYPO": str(files["typo"]),
             "FILE/sub": str(files["file"] / "sub"), "FILE": str(files["file"]),
             "BLOCKED": str(files["blocked"])}
    flags = [subst.get(f, f) for f in flags]
    if "--out" not in flags:
        flags += ["--out", str(tmp_path / "out")]
    code_, err = _run(_argv(command, tmp_path, *flags), capsys)
    _check(code_, err, code, f"ugw {command}: error: ", needle)


SPECIFIC = [
    (["explore", "--plate", "1x"], 2, "argument --plate: plate '1x': expected WxH"),
    (["explore", "--plate", "0x1"], 2, "width and height must be positive"),
    (["explore", "--plate", "2000x1"], 1, "plate.width: must be <= 1000"),
    (["explore", "--plate", "1.7x1:400"], 1, "plate.angle_deg: must be <= 360"),
    (["explore", "--start", "abc"], 2, "argument --start: 'abc': expected X,Y"),
    (["explore", "--start", "1,2,3,4"], 2, "expected X,Y[,YAW_DEG]"),
    (["explore", "--start", "nan,nan"], 1, "explorer.start_x: must be finite"),
    (["explore", "--start", "5,5"], 1, "the start (5, 5) m is off the plate"),
    (["explore", "--strategy", "bogus"], 2, "argument --strategy: invalid choice"),
    (["explore", "--grid", "hexagonal"], 2, "argument --grid: invalid choice"),
    (["benchmark", "--runs", "ten"], 2, "argument --runs: invalid int value"),
    (["benchmark", "--strategies", "bogus"], 1, "--strategies: unknown bogus"),
    (["benchmark", "--strategies", ","], 2, "expected a comma-separated list"),
    (["benchmark", "--plate", "1x"], 2, "argument --plate"),
    (["echo", "--position", "abc"], 1, "position 'abc': expected X,Y"),
    (["echo", "--position", "nan,0"], 1, "position 'nan,0': must be finite"),
    (["echo", "--position", "3,3"], 1, "not inside"),
    (["echo", "--plate", "1x"], 1, "plate '1x': expected WxH"),
    (["echo", "--plate", "1e308x1"], 1, "plate.width: must be <= 1000"),
    (["echo", "--fs", "0"], 1, "signal.sampling_rate: must be >= 50000"),
    (["echo", "--fs", "60e3"], 1, "must exceed twice the centre frequency"),
    (["echo", "--fs", "fast"], 2, "argument --fs: invalid float value"),
    (["echo", "--snr", "nan"], 1, "simulation.snr_db: must be finite"),
    (["echo", "--detector", "guess"], 2, "argument --detector: invalid choice"),
    (["dispersion", "--fmax", "-1"], 1, "--fmax must be positive"),
    (["dispersion", "--fmax", "nan"], 1, "--fmax must be positive"),
    (["dispersion", "--points", "1"], 1, "--points ≥ 2"),
    (["dispersion", "--thickness", "0"], 1, "plate.thickness: must be > 0"),
    (["process", "MISSING.h5"], 1, "MISSING.h5: no such dataset file"),
    (["process", "DIR"], 1, "a directory, not a dataset file"),
    (["process", "FILE"], 1, "FILE: not a readable ugw-dataset HDF5 file"),
    (["process", "MISSING.h5", "--backend", "oracle"], 2, "argument --backend: invalid choice"),
    (["process"], 2, "the following arguments are required: DATASET.h5"),
    (["calibrate", "MISSING.h5"], 1, "MISSING.h5: no such dataset file"),
    (["calibrate", "FILE"], 1, "FILE: not a readable ugw-dataset HDF5 file"),
    (["calibrate"], 2, "the following arguments are required: DATASET.h5"),
    (["simulate-dataset", "--dataset", "DIR/sub/x.h5"], 1, "cannot create dataset file"),
    (["simulate-dataset", "--dataset", "FILE"], 1, "dataset file exists; choose another file "
                                                    "or pass --overwrite"),
    (["simulate-dataset", "--step", "0"], 1, "step > 0"),
    (["simulate-dataset", "--margin", "5"], 1, "no room for rows 5 m from the edges"),
    (["simulate-dataset", "--path", "explore"], 1, "--explore-result"),
    (["simulate-dataset", "--path", "explore", "--explore-result", "MISSING.json"], 1,
     "MISSING.json: cannot read the exploration result"),
    (["simulate-dataset", "--path", "explore", "--explore-result", "FILE"], 1,
     "not a `ugw explore` result.json"),
    (["simulate-dataset", "--tracker-dropout", "2"], 1, "tracker_dropout_rate: must be <= 1"),
    (["simulate-dataset", "--path", "spiral"], 2, "argument --path: invalid choice"),
]


@pytest.mark.parametrize(("argv", "code", "needle"), SPECIFIC,
                         ids=[" ".join(c[0]) for c in SPECIFIC])
def test_subcommand_flags(tmp_path: Path, files: dict[str, Path],
                          capsys: pytest.CaptureFixture[str], argv: list[str], code: int,
                          needle: str) -> None:
    def sub(text: str) -> str:
        for key, path in (("MISSING", tmp_path / "MISSING"), ("DIR", files["dir"]),
                          ("FILE", files["file"])):
            text = text.replace(key, str(path))
        return text

    argv = [sub(a) for a in argv] + ["--out", str(tmp_path / "out")]
    code_, err = _run(argv, capsys)
    _check(code_, err, code, f"ugw {argv[0]}: error: ", sub(needle))


@pytest.mark.parametrize("broken", DATASETS, ids=[b.name for b in DATASETS])
def test_process_every_corpus_file(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                   broken: Broken) -> None:
    path = broken.build(tmp_path)
    code, err = _run(["process", str(path), "--out", str(tmp_path / "out")], capsys)
    _check(code, err, 1, f"ugw process: error: {path}: ", broken.message)


def test_unknown_flag_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _run(["explore", "--no-such-flag", "--out", str(tmp_path)], capsys)
    _check(code, err, 2, "unrecognized arguments: --no-such-flag")


@pytest.mark.parametrize("argv", [[], ["bogus"]])
def test_top_level_usage_errors_exit_2(capsys: pytest.CaptureFixture[str],
                                       argv: list[str]) -> None:
    code, err = _run(argv, capsys)
    _check(code, err, 2, "required: COMMAND" if not argv else "invalid choice: 'bogus'")


def test_real_interpreter_no_traceback(tmp_path: Path) -> None:
    """The same guarantees through `python -m explorer.cli.main` (a fresh interpreter)."""
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"\xff\xfe")
    broken = DATASETS[[b.name for b in DATASETS].index("superblock flipped")].build(tmp_path)
    for argv, code, needle in [
        (["process", str(broken), "--config", str(bad)], 1, "not UTF-8 text"),
        (["process", str(broken)], 1, "corrupted"),
        (["explore", "--start", "1;2"], 2, "expected X,Y"),
    ]:
        r = subprocess.run([sys.executable, "-m", "explorer.cli.main", *argv, "--out",
                            str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
        _check(r.returncode, r.stderr, code, needle)
        assert r.stdout == ""


def _limit_memory() -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))


def test_out_of_memory_is_one_line(tmp_path: Path) -> None:
    """An input that asks for 8 TB (10¹² frequencies) fails cleanly, in a 4 GB sandbox."""
    r = subprocess.run([sys.executable, "-m", "explorer.cli.main", "dispersion", "--points",
                        str(10**12), "--out", str(tmp_path / "out")], capture_output=True,
                       text=True, timeout=120, preexec_fn=_limit_memory)
    _check(r.returncode, r.stderr, 1, "ugw dispersion: error: out of memory")
