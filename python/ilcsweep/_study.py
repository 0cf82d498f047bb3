"""A study directory, read back as DataFrames (the files are those docs/outputs.md describes)."""

from __future__ import annotations

import json
import math
import pathlib
from typing import TYPE_CHECKING, Any, Dict, Optional, Union

if TYPE_CHECKING:  # pandas is imported when a table is first read (import ilcsweep stays quick)
    import pandas as pd

PathLike = Union[str, "pathlib.Path"]


def _number(v: Any) -> Any:
    """A JSON value with the strings "inf", "-inf" and "nan" (how the study files write them)
    made floats."""
    if isinstance(v, str) and v in ("inf", "-inf", "+inf", "nan", "∞", "-∞"):
        return float(v.replace("∞", "inf"))
    return v


def _numbers(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _numbers(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_numbers(x) for x in v]
    return _number(v)


class Study:
    """A finished (or stopped) study: its directory and what it wrote there.

    Every table is read from the files the study wrote (the same files the command line
    writes), so a `Study` opened later, or on another machine, gives the same DataFrames.
    """

    def __init__(self, path: PathLike, outcome: Optional[Dict[str, Any]] = None):
        self.path = pathlib.Path(path)
        if not (self.path / "manifest.json").is_file():
            from . import ConfigError

            raise ConfigError(f"open({self.path}): no manifest.json there (not the out of a study)")
        self._outcome = outcome or {}
        self._trials: Optional[pd.DataFrame] = None

    def __repr__(self) -> str:
        m = self.manifest
        return (
            f"Study({str(self.path)!r}, command={m.get('command')!r}, "
            f"status={m.get('status', 'complete')!r})"
        )

    def __fspath__(self) -> str:
        return str(self.path)

    # -- what the study is ---------------------------------------------------------------
    @property
    def manifest(self) -> Dict[str, Any]:
        """manifest.json as a dict: the command, the resolved configuration, the engine, the
        identity, the status (complete, interrupted, failed) and the timings."""
        with open(self.path / "manifest.json", encoding="utf-8") as f:
            return json.load(f)

    @property
    def command(self) -> str:
        """run, sweep or tune."""
        return str(self.manifest.get("command"))

    @property
    def complete(self) -> bool:
        """Whether the study ran to its end (its outputs are all written)."""
        return self.manifest.get("status", "complete") == "complete"

    @property
    def text(self) -> Optional[str]:
        """What the runtime said of a study that stopped before its outputs (a shard, a
        partial merge, a tune round pending), else None."""
        return self._outcome.get("text")

    # -- tables --------------------------------------------------------------------------
    @property
    def summary(self) -> pd.DataFrame:
        """The per-trial summary (summary.csv: one row per trial, per point for a sweep;
        `inf` for a failed arm's metric); for a tune, its candidates (candidates.csv)."""
        name = "candidates.csv" if self.command == "tune" else "summary.csv"
        return self._csv(name)

    @property
    def points(self) -> pd.DataFrame:
        """A sweep's grid points (points.csv) or a tune's candidates (candidates.csv)."""
        return self._csv("candidates.csv" if self.command == "tune" else "points.csv")

    @property
    def trials(self) -> pd.DataFrame:
        """The per-arm rows (trials.parquet or trials.csv: one row per arm and trial), read
        once, when first asked for."""
        if self._trials is None:
            self._trials = self.trials_arrow().to_pandas()
        return self._trials

    def trials_arrow(self):
        """The per-arm rows as a pyarrow Table."""
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq

        pq_path, csv_path = self.path / "trials.parquet", self.path / "trials.csv"
        if pq_path.is_file():
            return pq.read_table(pq_path)
        if csv_path.is_file():
            return pacsv.read_csv(csv_path)
        from . import RunError

        raise RunError(
            f"{self.path}: no per-arm rows (the study ran with rows='none', or is not complete)"
        )

    def trials_polars(self):
        """The per-arm rows as a polars DataFrame (needs polars)."""
        import polars as pl

        return pl.from_arrow(self.trials_arrow())

    @property
    def ranking(self) -> pd.DataFrame:
        """A sweep's ranking (best.json `ranking`: rank from 1, the point, its parameters, the
        objective with its 95% interval, `indistinguishable_from_best` (the ≈ mark), the shares
        diverged and never tracked, and feasibility); a tune's candidates, best first."""
        if self.command == "tune":
            df = self._csv("candidates.csv")
            return df.sort_values("objective", kind="stable").reset_index(drop=True)
        best = self._best_json()
        rows = []
        for r, entry in enumerate(best.get("ranking", []), start=1):
            e = _numbers(entry)
            row: Dict[str, Any] = {"rank": r, "point": e.get("point")}
            row.update(e.get("params", {}))
            row["objective"] = e.get("objective_value")
            lo, hi = (e.get("objective_ci95") or [math.nan, math.nan])[:2]
            row["ci_lo"], row["ci_hi"] = lo, hi
            row["indistinguishable_from_best"] = e.get("indistinguishable_from_best")
            for k, v in e.items():
                if k in ("params", "objective_value", "objective_ci95", "point"):
                    continue
                if isinstance(v, dict):
                    for kk, vv in v.items():
                        row[f"{k}.{kk}"] = vv
                elif isinstance(v, list):
                    for i, vv in enumerate(v):
                        row[f"{k}.{i}"] = vv
                elif k not in row:
                    row[k] = v
            rows.append(row)
        import pandas as pd

        return pd.DataFrame(rows)

    @property
    def robust(self) -> pd.DataFrame:
        """A sweep's robust ranking (robust.csv; `objective_over="worst:AXIS"` or
        `"mean:AXIS"`): one row per combination of the other axes, best first, with its
        combined objective and interval, the ≈ mark, where the worst is, its members and
        diverged share (docs/sweep.md, "Robust selection")."""
        if self.complete and not (self.path / "robust.csv").is_file():
            from . import RunError

            raise RunError(
                f"{self.path}: no robust.csv (the sweep ran without objective_over='worst:AXIS' or 'mean:AXIS')"
            )
        return self._csv("robust.csv")

    @property
    def best(self) -> Dict[str, Any]:
        """The best point or candidate (best.json `best`), with "inf" made float('inf')."""
        return _numbers(self._best_json().get("best", {}))

    @property
    def best_json(self) -> Dict[str, Any]:
        """best.json whole (the objective, the intervals' method, ties, the ≈ set)."""
        return _numbers(self._best_json())

    @property
    def plots(self) -> Dict[str, pathlib.Path]:
        """The figures the study drew, by file name (SVG)."""
        return {p.name: p for p in sorted(self.path.glob("*.svg"))}

    @property
    def files(self) -> Dict[str, pathlib.Path]:
        """Every file in the study directory, by name (chunks/ and rounds/ aside)."""
        return {p.name: p for p in sorted(self.path.iterdir()) if p.is_file()}

    # -- helpers -------------------------------------------------------------------------
    def _csv(self, name: str) -> pd.DataFrame:
        p = self.path / name
        if not p.is_file():
            from . import RunError

            raise RunError(f"{self.path}: no {name} (a {self.command} that is not complete writes none)")
        import pandas as pd

        return pd.read_csv(p)

    def _best_json(self) -> Dict[str, Any]:
        p = self.path / "best.json"
        if not p.is_file():
            from . import RunError

            raise RunError(f"{self.path}: no best.json (only a complete sweep or tune ranks)")
        with open(p, encoding="utf-8") as f:
            return json.load(f)
