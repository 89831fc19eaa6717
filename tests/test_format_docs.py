"""docs/dataset-format.md and docs/result-format.md against what the code really writes.

Every group, dataset and attribute of the shipped sample dataset, with its dtype, must be in
docs/dataset-format.md; every key of a short `ugw explore` run's result.json (seed 0, 0.6 m)
must be in docs/result-format.md, as must every stop reason and exit code of the code.
"""

import json
import re
from pathlib import Path

import h5py
import numpy as np
import pytest

from explorer.cli.common import EXIT_ERROR, EXIT_FAULT, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE
from explorer.cli.main import main
from explorer.engine.result import FAULT_STOPS, STOP_INTERRUPTED
from ugw_slam.io.dataset import FORMAT_NAME, FORMAT_VERSION

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "datasets" / "sample_lawnmower" / "sample_lawnmower.h5"
DATASET_DOC = ROOT / "docs" / "dataset-format.md"
RESULT_DOC = ROOT / "docs" / "result-format.md"


def code_names(text: str) -> set[str]:
    """Every identifier, path and path component inside a `code span` of the text."""
    names: set[str] = set()
    for span in re.findall(r"`([^`\n]+)`", text):
        for token in re.findall(r"[A-Za-z_/][\w./-]*", span):
            names.add(token)
            names.update(part for part in re.split(r"[./]", token) if part)
    return names


def table_rows(text: str) -> dict[str, list[str]]:
    """Markdown table rows keyed by their first cell without backticks: {name: cells}."""
    rows = {}
    for line in text.splitlines():
        if line.startswith("| `"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            rows[cells[0].strip("`")] = cells
    return rows


def dtype_word(value: object) -> str:
    """The doc's type word of an HDF5 value: float64, int64 or string."""
    if isinstance(value, str | bytes):
        return "string"
    return np.asarray(value).dtype.name


def sample_objects() -> tuple[dict[str, object], dict[str, tuple[str, dict[str, object]]]]:
    """The sample's root attributes and {"/path": (kind or dtype, attributes)} of the rest."""
    objects: dict[str, tuple[str, dict[str, object]]] = {}
    with h5py.File(SAMPLE, "r") as f:
        root = dict(f.attrs)

        def visit(name: str, obj: h5py.Group | h5py.Dataset) -> None:
            kind = obj.dtype.name if isinstance(obj, h5py.Dataset) else "group"
            objects["/" + name] = (kind, dict(obj.attrs))

        f.visititems(visit)
    return root, objects


def test_dataset_doc_names_every_field_of_the_sample() -> None:
    text = DATASET_DOC.read_text(encoding="utf-8")
    names = code_names(text)
    rows = table_rows(text)
    root, objects = sample_objects()
    assert root["format"] == FORMAT_NAME and int(root["version"]) == FORMAT_VERSION
    for name, value in root.items():
        assert name in names, f"root attribute {name!r} is not in {DATASET_DOC.name}"
        assert name in rows, f"root attribute {name!r} has no table row"
        assert rows[name][1].startswith(dtype_word(value)), \
            f"root attribute {name!r}: the doc says {rows[name][1]!r}, the file {value!r}"
    for path, (kind, attrs) in objects.items():
        assert path in names, f"{path} is not in {DATASET_DOC.name}"
        if kind != "group":
            assert path in rows, f"{path} has no table row"
            assert rows[path][1] == kind, f"{path}: the doc says {rows[path][1]}, the file {kind}"
        for name, value in attrs.items():
            assert name in rows, f"attribute {name!r} of {path} has no table row"
            assert rows[name][1].startswith(dtype_word(value)), \
                f"attribute {name!r} of {path}: the doc says {rows[name][1]!r}"


def test_dataset_doc_lists_the_optional_root_attributes() -> None:
    """The reader's optional attributes (DatasetMeta fields with a None default)."""
    from dataclasses import fields

    from ugw_slam.io.dataset import DatasetMeta

    rows = table_rows(DATASET_DOC.read_text(encoding="utf-8"))
    for f in fields(DatasetMeta):
        assert f.name in rows, f"DatasetMeta.{f.name} has no row in {DATASET_DOC.name}"
        required = rows[f.name][2]
        assert required.startswith("no" if f.default is None else "yes"), \
            f"{f.name}: the doc says required = {required!r}"


def keys(value: object, prefix: str = "") -> set[str]:
    """Dotted key paths of every dict inside `value` (list items by their first element)."""
    out: set[str] = set()
    if isinstance(value, dict):
        for k, v in value.items():
            out.add(prefix + k)
            out |= keys(v, f"{prefix}{k}.")
    elif isinstance(value, list) and value and isinstance(value[0], dict):
        out |= keys(value[0], prefix)
    return out


@pytest.fixture(scope="module")
def explore_result(tmp_path_factory: pytest.TempPathFactory) -> dict:
    tmp = tmp_path_factory.mktemp("explore")
    config = tmp / "short.toml"
    config.write_text("[explorer]\nmax_distance = 0.6\n", encoding="utf-8")
    out = tmp / "run"
    code = main(["explore", "--seed", "0", "--config", str(config), "--out", str(out),
                 "--no-gif"])
    assert code == EXIT_OK
    return json.loads((out / "result.json").read_text(encoding="utf-8"))


def test_result_doc_names_every_key_of_an_explore_result(explore_result: dict) -> None:
    names = code_names(RESULT_DOC.read_text(encoding="utf-8"))
    missing = sorted(k for k in keys(explore_result) if k.rsplit(".", 1)[-1] not in names)
    assert not missing, f"result.json keys not in {RESULT_DOC.name}: {missing}"
    top = set(explore_result)
    undocumented = sorted(k for k in top if k not in names)
    assert not undocumented, f"top-level keys not in {RESULT_DOC.name}: {undocumented}"


def test_result_doc_lists_the_stop_reasons_and_exit_codes() -> None:
    text = RESULT_DOC.read_text(encoding="utf-8")
    names = code_names(text)
    for reason in sorted(FAULT_STOPS | {STOP_INTERRUPTED, "no_valid_frontier", "max_distance",
                                        "path_done"}):
        assert reason in names, f"stop reason {reason!r} is not in {RESULT_DOC.name}"
    codes = {int(m) for m in re.findall(r"^\| (\d+) \|", text, flags=re.MULTILINE)}
    assert codes == {EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_FAULT, EXIT_INTERRUPTED}
