"""mypy finds no type error in the public API and the modules it is defined in.

The files and the settings are the ``[tool.mypy]`` section of pyproject.toml (`mypy` in the
repository root runs the same check); the cache lives in the test's temporary folder, so the
check is cold as on a clean clone (10–20 s here, on two shared cores).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from mypy import api

import explorer
import ugw_slam

ROOT = Path(__file__).resolve().parents[1]


def _module_file(module: str) -> str:
    """The repository-relative path of a project module."""
    path = ROOT.joinpath(*module.split("."))
    return str((path / "__init__.py" if path.is_dir() else path.with_suffix(".py"))
               .relative_to(ROOT))


def _checked_files() -> list[str]:
    """The files of ``[tool.mypy]`` in pyproject.toml."""
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    files: list[str] = config["tool"]["mypy"]["files"]
    return files


def test_mypy_checks_every_module_of_the_public_api() -> None:
    files = set(_checked_files())
    homes = {*explorer._HOMES.values(), *ugw_slam._HOMES.values()}
    missing = {_module_file(m) for m in {"explorer", "ugw_slam", *homes}} - files
    assert not missing, f"add to [tool.mypy] files in pyproject.toml: {sorted(missing)}"


def test_the_public_api_type_checks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    out, err, status = api.run(["--config-file", "pyproject.toml",
                                "--cache-dir", str(tmp_path / "mypy-cache")])
    assert status == 0, out + err
    assert out.startswith(f"Success: no issues found in {len(_checked_files())} source files"), out
