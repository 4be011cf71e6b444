"""The results table: a CSV file with one row per finished job, appended and fsynced row by row.

Killing a run can at worst leave a partial last line; :meth:`ResultsTable.repair` drops it before
anything is appended (and only in a file whose header is this table's: a foreign or binary file is
refused untouched), so a resumed run never duplicates or corrupts rows.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path

COLUMNS = (
    "scenario", "planner", "predictor", "replan_every", "outcome", "detail", "steps", "feasible",
    "feasibility_detail", "plan_ms_median", "plan_ms_p95", "plan_ms_max", "plan_calls", "stage_ms",
    "min_obstacle_distance", "obstacle_cost", "steering_rate", "long_jerk", "fallbacks", "config_hash",
    "version", "wall_s", "worker", "finished_at", "scenario_file", "cr_valid", "cr_detail", "cr_cost",
    "cost_function", "at_fault", "predict_ms_median", "predict_prepare_s",
)
"""Columns of results.csv. ``stage_ms`` is a JSON object of per-stage median times [ms];
``feasible`` is true / false / empty (not checked); outcomes are success, time_limit, collision,
invalid (from the simulator's judge) or error, timeout (from the harness). ``cr_valid`` is CommonRoad's
own verdict (``valid_solution``: goal reached, no collision, feasible) true / false / empty (not checked),
``cr_cost`` the CommonRoad benchmark cost of ``cost_function``. ``at_fault`` is true / false
for collisions (riskplan.metrics.at_fault), empty otherwise; ``predict_ms_median`` is the median
predictor call [ms] (not part of the planning time), ``predict_prepare_s`` the predictor's
per-scenario preparation [s] (WaleNet: computing or loading the cached predictions). ``wall_s`` is
the job's wall time [s]: its planner's run plus an equal share of its scenario's load (one load
serves all planners of a scenario, :func:`riskplan.bench.execute.run_group`)."""

FLOAT_COLUMNS = ("plan_ms_median", "plan_ms_p95", "plan_ms_max", "min_obstacle_distance", "obstacle_cost",
                 "steering_rate", "long_jerk", "wall_s", "cr_cost", "predict_ms_median", "predict_prepare_s")
INT_COLUMNS = ("replan_every", "steps", "plan_calls", "fallbacks")
HARNESS_OUTCOMES = ("error", "timeout")


class TableError(ValueError):
    """A results table that cannot be read (missing, empty, wrong header, malformed row)."""


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(round(value, 6))
    if isinstance(value, dict):
        return json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in value.items()}, sort_keys=True)
    return str(value).replace("\r", " ").replace("\n", " ")


def parse_row(raw: dict) -> dict:
    """Typed values of a row read back from the CSV (floats, ints, feasible as bool or None, stage_ms dict)."""
    row = dict(raw)
    for col in FLOAT_COLUMNS:
        row[col] = float(row[col]) if row.get(col) not in (None, "") else math.nan
    for col in INT_COLUMNS:
        row[col] = int(float(row[col])) if row.get(col) not in (None, "") else 0
    feas = row.get("feasible", "")
    row["feasible"] = True if feas == "true" else False if feas == "false" else None
    crv = row.get("cr_valid", "")
    row["cr_valid"] = True if crv == "true" else False if crv == "false" else None
    fault = row.get("at_fault", "")
    row["at_fault"] = True if fault == "true" else False if fault == "false" else None
    row["stage_ms"] = json.loads(row["stage_ms"]) if row.get("stage_ms") else {}
    return row


class ResultsTable:
    """``DIR/results.csv``: append rows durably, read them back, know which jobs are finished."""

    FILENAME = "results.csv"

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)
        self.path = self.directory / self.FILENAME

    def exists(self) -> bool:
        return self.path.is_file()

    def check(self) -> None:
        """Check that an existing file is a results table of this layout before anything writes to it.

        Raises
        ------
        TableError (one line) for a file that is not UTF-8 text (binary), has no or another header
        (a foreign CSV or a table of another layout); the file is left untouched.
        """
        if self.path.exists() and not self.path.is_file():
            raise TableError(f"{self.path} is not a file; use another --out")
        if not self.exists() or self.path.stat().st_size == 0:
            return
        data = self.path.read_bytes()
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            raise TableError(f"{self.path} is not a results table (not UTF-8 text); it was left untouched, "
                             "use another --out") from None
        if "\x00" in text:
            raise TableError(f"{self.path} is not a results table (binary data); it was left untouched, "
                             "use another --out")
        first = text.split("\n", 1)[0].rstrip("\r")
        try:
            header = next(csv.reader([first]), [])
        except csv.Error:
            header = []
        if header != list(COLUMNS):
            what = ("lacks the results header" if not {"scenario", "planner", "outcome"} <= set(header)
                    else "has another column layout")
            raise TableError(f"{self.path} is not a results table of this riskplan version ({what}); it was left "
                             "untouched, use another --out")
        if "\n" not in text:
            raise TableError(f"{self.path} has a partial header line; it was left untouched, use another --out")

    def repair(self) -> int:
        """Drop a partial last line (no trailing newline, left by a killed run); returns bytes dropped.

        Only a file that passes :meth:`check` is touched (TableError otherwise).
        """
        self.check()
        if not self.exists():
            return 0
        data = self.path.read_bytes()
        if not data or data.endswith(b"\n"):
            return 0
        cut = data.rfind(b"\n") + 1
        with open(self.path, "r+b") as fh:
            fh.truncate(cut)
            fh.flush()
            os.fsync(fh.fileno())
        return len(data) - cut

    def _ensure_header(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        if not self.exists() or self.path.stat().st_size == 0:
            with open(self.path, "w", newline="") as fh:
                csv.writer(fh).writerow(COLUMNS)
                fh.flush()
                os.fsync(fh.fileno())
            return
        self._upgrade_header()

    def _upgrade_header(self) -> None:
        """A table written with fewer columns (an older version) is rewritten with the current header,
        its rows' new cells empty (atomically), so that appended rows match the header."""
        with open(self.path, newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None or tuple(header) == COLUMNS or not set(header) <= set(COLUMNS):
                return
            rows = [dict(zip(header, cells, strict=True)) for cells in reader if len(cells) == len(header)]
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            w.writerows([[r.get(c, "") for c in COLUMNS] for r in rows])
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)

    def append(self, row: dict) -> None:
        """Append one row (missing columns empty, unknown keys an error), flushed and fsynced."""
        unknown = set(row) - set(COLUMNS)
        if unknown:
            raise ValueError(f"unknown result columns: {', '.join(sorted(unknown))}")
        self._ensure_header()
        buf = io.StringIO()
        csv.writer(buf).writerow([_cell(row.get(c)) for c in COLUMNS])
        with open(self.path, "a", newline="") as fh:
            fh.write(buf.getvalue())
            fh.flush()
            os.fsync(fh.fileno())

    def read(self, strict: bool = True) -> list[dict]:
        """All rows, typed (see :func:`parse_row`).

        Raises
        ------
        TableError when the file is missing, has no header, a wrong header, or (strict) a malformed row.
        """
        if not self.exists():
            raise TableError(f"no results table {self.path}")
        try:
            return self._read(strict)
        except UnicodeDecodeError:
            raise TableError(f"{self.path} is not a results table (not UTF-8 text)") from None
        except csv.Error as exc:
            raise TableError(f"{self.path} is not a results table ({exc})") from None

    def _read(self, strict: bool) -> list[dict]:
        with open(self.path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise TableError(f"results table {self.path} is empty")
            missing = [c for c in ("scenario", "planner", "outcome") if c not in header]
            if missing:
                raise TableError(f"results table {self.path} lacks the columns {', '.join(missing)}")
            rows = []
            for lineno, cells in enumerate(reader, start=2):
                if not cells:
                    continue
                if len(cells) != len(header):
                    if strict:
                        raise TableError(f"results table {self.path} line {lineno}: {len(cells)} cells, "
                                         f"header has {len(header)}")
                    continue
                try:
                    rows.append(parse_row(dict(zip(header, cells, strict=True))))
                except (ValueError, json.JSONDecodeError) as exc:
                    if strict:
                        raise TableError(f"results table {self.path} line {lineno}: {exc}") from None
        return rows

    def finished(self, retry: tuple[str, ...] = ()) -> dict[tuple, dict]:
        """Rows by job key (scenario, planner, predictor, replan_every), last row winning.

        Rows whose outcome is in ``retry`` are left out (their jobs run again).
        """
        if not self.exists():
            return {}
        out = {}
        for row in self.read(strict=False):
            if row["outcome"] in retry:
                continue
            out[(row["scenario"], row["planner"], row["predictor"], int(row["replan_every"]))] = row
        return out

    def drop(self, keys: set[tuple]) -> int:
        """Rewrite the table without the rows of ``keys`` (atomically: temporary file, fsync, rename)."""
        if not self.exists() or not keys:
            return 0
        with open(self.path, newline="") as fh:
            reader = csv.reader(fh)
            header = next(reader)
            kept, dropped = [header], 0
            idx = [header.index(c) for c in ("scenario", "planner", "predictor", "replan_every")]
            for cells in reader:
                if len(cells) == len(header):
                    k = (cells[idx[0]], cells[idx[1]], cells[idx[2]], int(float(cells[idx[3]] or 0)))
                    if k in keys:
                        dropped += 1
                        continue
                kept.append(cells)
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as fh:
            csv.writer(fh).writerows(kept)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)
        return dropped
