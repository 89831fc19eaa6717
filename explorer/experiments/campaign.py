"""A campaign folder on disk, so that Ctrl-C keeps every finished run and `--resume` ends it.

Layout of the --out folder of `ugw benchmark` and `ugw stress`:

- ``config.toml``: the resolved configuration (the command line writes it before any run);
- ``campaign.json``: what the campaign is (`CampaignSpec`: command, strategies, runs per
  strategy, first seed, stress scenarios), written before the first run;
- ``runs.jsonl``: one finished run per line (`RunRecord.to_json`, with the stress scenario
  and strength in front), appended, flushed and fsync'd as each run finishes, in the order
  they finish; rewritten in job order with the results (`write_runs`);
- the tables, result.json and figures, written when the campaign completes.

`RunLog.start` begins a campaign; `RunLog.resume` reads one back with the runs already
done. Runs are deterministic functions of the configuration and the seed, so the runs
loaded and the runs still to do make the same campaign as an uninterrupted one.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from explorer.experiments.runs import Job, RunRecord
from ugw_slam.core.errors import ConfigError

CAMPAIGN_FILE = "campaign.json"
RUNS_FILE = "runs.jsonl"


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign runs: every strategy `runs` times, seeds first_seed … (per scenario)."""

    command: str
    strategies: tuple[str, ...]
    runs: int
    first_seed: int
    #: stress only: the (scenario, strength) cells
    scenarios: tuple[tuple[str, float], ...] = ()

    @property
    def tag_names(self) -> tuple[str, ...]:
        """The job tags that come before (strategy, seed) in a run's key."""
        return ("scenario", "strength") if self.command == "stress" else ()

    def to_json(self) -> dict[str, Any]:
        return {"command": self.command, "strategies": list(self.strategies),
                "runs": self.runs, "first_seed": self.first_seed,
                "scenarios": [{"scenario": n, "strength": s} for n, s in self.scenarios]}

    @classmethod
    def read(cls, out: Path, command: str) -> CampaignSpec:
        """The campaign of folder `out`; ConfigError if it has none or another command's."""
        path = out / CAMPAIGN_FILE
        if not path.is_file():
            raise ConfigError(f"--resume {out}: no {CAMPAIGN_FILE} in it (not the folder of "
                              f"a ugw {command} campaign)")
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            spec = cls(command=str(data["command"]),
                       strategies=tuple(str(s) for s in data["strategies"]),
                       runs=int(data["runs"]), first_seed=int(data["first_seed"]),
                       scenarios=tuple((str(c["scenario"]), float(c["strength"]))
                                       for c in data["scenarios"]))
        except (ValueError, KeyError, TypeError) as exc:
            raise ConfigError(f"{path}: not a campaign file ({exc})") from None
        if spec.command != command:
            raise ConfigError(f"--resume {out}: that folder holds a ugw {spec.command} "
                              f"campaign, not ugw {command}")
        return spec

    def check_flag(self, flag: str, given: Any, stored: Any,
                   show: Callable[[Any], str] = str) -> None:
        """ConfigError if a flag given with --resume (not None) differs from the campaign's
        value; `show` writes a value as the flag would take it."""
        if given is not None and given != stored:
            raise ConfigError(f"--resume: {flag} {show(given)} contradicts the campaign being "
                              f"resumed ({flag} {show(stored)}); leave {flag} out")


class RunLog:
    """runs.jsonl of one campaign folder; `done` holds the runs already finished by key."""

    def __init__(self, out: Path, spec: CampaignSpec, done: dict[tuple, RunRecord]) -> None:
        self.out = out
        self.spec = spec
        self.done = done

    @property
    def path(self) -> Path:
        return self.out / RUNS_FILE

    @classmethod
    def start(cls, out: Path, spec: CampaignSpec) -> RunLog:
        """Write campaign.json and an empty runs.jsonl (before the first run)."""
        _write_atomic(out / CAMPAIGN_FILE, json.dumps(spec.to_json(), indent=1) + "\n")
        _write_atomic(out / RUNS_FILE, "")
        return cls(out, spec, {})

    @classmethod
    def resume(cls, out: Path, command: str) -> RunLog:
        """The campaign of `out` with the runs it finished (a last line cut short by a kill
        while it was written is dropped, and the file rewritten without it)."""
        spec = CampaignSpec.read(out, command)
        path = out / RUNS_FILE
        lines = path.read_text(encoding="utf-8").splitlines() if path.is_file() else []
        done: dict[tuple, RunRecord] = {}
        kept: list[str] = []
        for k, line in enumerate(lines):
            try:
                data = json.loads(line)
                key = (*(data[n] for n in spec.tag_names), data["strategy"], data["seed"])
                done[key] = RunRecord.from_json(data)
            except (ValueError, KeyError, TypeError):
                if k == len(lines) - 1:
                    break
                raise ConfigError(f"{path}:{k + 1}: not a run record") from None
            kept.append(line)
        _write_atomic(path, "".join(line + "\n" for line in kept))
        return cls(out, spec, done)

    def append(self, job: Job, record: RunRecord) -> None:
        """Add one finished run to runs.jsonl, on disk when this returns."""
        with self.path.open("a", encoding="utf-8") as f:
            f.write(_line(dict(job.tags), record))
            f.flush()
            os.fsync(f.fileno())


def write_runs(out: Path, runs: Iterable[tuple[Mapping[str, Any], RunRecord]]) -> None:
    """runs.jsonl of a complete campaign: (tags, record) per run, in job order."""
    _write_atomic(out / RUNS_FILE, "".join(_line(tags, r) for tags, r in runs))


def _line(tags: Mapping[str, Any], record: RunRecord) -> str:
    data = {**tags, **record.to_json()}
    if not math.isfinite(data["min_edge_distance_m"]):
        data["min_edge_distance_m"] = None  # a run that crashed before it started
    return json.dumps(data) + "\n"


def _write_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` through a temporary file, so `path` is never half-written."""
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
