"""docs/tutorial.md runs as written: its python blocks, in order, in one namespace, in a
fresh working directory, print the lines the page shows (numbers aside), and the new
strategy is benchmarked."""

from __future__ import annotations

import contextlib
import io
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from ugw_slam.core.registry import ROLE_HOMES, registry

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "tutorial.md"
#: a python block, and the text block right after it (the output it printed), if any
BLOCK = re.compile(r"^```python\n(?P<code>.*?)^```\n(?:\n```text\n(?P<shown>.*?)^```$)?",
                   re.S | re.M)


def blocks(text: str) -> list[tuple[int, str, str | None]]:
    """(lines before the code, code, the output shown after it or None) of every python
    block."""
    return [(text.count("\n", 0, m.start("code")), m["code"], m["shown"])
            for m in BLOCK.finditer(text)]


def _shape(text: str) -> str:
    """`text` with every number as ``#`` and no trailing blank lines: what a block prints,
    line by line, independent of the numbers a change of the simulation may move."""
    return re.sub(r"[0-9]+(\.[0-9]+)?", "#", text).rstrip("\n")


@pytest.fixture
def registries_kept() -> Iterator[None]:
    """Every registry as it was before the test (the tutorial registers a strategy)."""
    saved = {role: dict(registry(role)._components) for role in ROLE_HOMES}
    yield
    for role, components in saved.items():
        reg = registry(role)
        reg._components.clear()
        reg._components.update(components)


def test_the_tutorial_runs_and_shows_what_it_prints(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch,
                                                    registries_kept: None) -> None:
    (tmp_path / "datasets").symlink_to(ROOT / "datasets")
    monkeypatch.chdir(tmp_path)
    found = blocks(TUTORIAL.read_text(encoding="utf-8"))
    assert len(found) == 5
    namespace: dict[str, Any] = {"__name__": "tutorial"}
    printed = []
    for line, code, shown in found:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            # padded so that a traceback names the page's own line numbers; without this
            # file's `from __future__ import annotations`, as a reader runs it
            exec(compile("\n" * line + code, str(TUTORIAL), "exec", dont_inherit=True),
                 namespace)
        printed.append(out.getvalue())
        assert _shape(out.getvalue()) == _shape(shown or ""), (
            f"docs/tutorial.md:{line + 1}: the block printed\n{out.getvalue()}")

    # 1: the first echo within 5 mm of the true nearest edge, and the figure
    assert abs(namespace["echo"].first_echo - namespace["truth"]) < 0.005
    assert (tmp_path / "echo.png").stat().st_size > 20_000
    # 2: the sample's plate within 5 mm at every corner
    assert namespace["processed"].corner_error < 0.005
    assert (tmp_path / "grid.png").stat().st_size > 20_000
    # 3: the registered strategy explored, and its result.json reads back the same
    run, again = namespace["run"], namespace["again"]
    assert run.strategy == "gain-per-metre" and run.coverage[-1] > 0.8
    assert again.to_json() == run.to_json()
    # 4: both strategies in the table, every run at least 5 cm from the true edges
    table = printed[-1]
    assert re.search(r"^\| gain-per-metre \| [0-9.]+ ± [0-9.]+ \| 3/3 \|", table, re.M)
    assert re.search(r"^\| proposed \| [0-9.]+ ± [0-9.]+ \| 3/3 \|", table, re.M)
    bench = namespace["bench"]
    assert bench.executor == "in-process" and not bench.unsafe_runs
    assert [s.n_runs for s in bench.summaries.values()] == [3, 3]
