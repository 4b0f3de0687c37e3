"""The campaign's results: one Parquet table, one row per (seed, strategy), written as it goes.

In the campaign directory:

* ``trials.parquet``: the table (:data:`SCHEMA`), sorted by strategy and seed;
* ``parts/part-*.parquet``: rows finished since the last merge, each part written whole to a
  temporary name and renamed, so a part on disk is always complete. A campaign that is
  interrupted (Ctrl-C, a killed driver, a lost machine) loses at most the rows it had not yet
  flushed; the next run with the same directory skips every (seed, strategy) already present;
* ``campaign.json``: the settings every row was produced with; a resume with another duration,
  tracker or outside share, or with another override under a strategy's name, is refused (a
  run may add strategies, or run some of them).

:meth:`CampaignStore.merge` folds the parts into the table (the newest row of a pair wins,
which is how a re-run error row is replaced) and deletes them.
"""

import json
import os
from pathlib import Path
import time

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

SCHEMA = pa.schema(
    [
        ("seed", pa.int64()),
        ("strategy", pa.string()),
        ("family", pa.string()),
        ("outside_envelope", pa.bool_()),
        ("people", pa.int64()),
        ("task", pa.string()),
        ("robot_speed_mps", pa.float64()),
        ("tracker_noise_m", pa.float64()),
        ("verdict", pa.string()),
        ("verdict_reasons", pa.string()),
        ("violation", pa.bool_()),
        ("moved_within_separation", pa.bool_()),
        ("min_distance_while_moving_m", pa.float64()),
        ("contact_threshold_m", pa.float64()),
        ("margin_m", pa.float64()),
        ("violation_duration_s", pa.float64()),
        ("unresolved_gap", pa.bool_()),
        ("stop_issued_fraction", pa.float64()),
        ("cycles", pa.int64()),
        ("mean_cycle_time_s", pa.float64()),
        ("no_human_cycle_time_s", pa.float64()),
        ("work_done_s", pa.float64()),
        ("time_taken_s", pa.float64()),
        ("throughput_kept", pa.float64()),
        ("idle_fraction", pa.float64()),
        ("people_present_fraction", pa.float64()),
        ("within_contact_fraction", pa.float64()),
        ("stops", pa.int64()),
        ("sim_seconds", pa.float64()),
        ("wall_seconds", pa.float64()),
        ("error", pa.string()),
        ("draws", pa.string()),
    ]
)
"""The table's columns (a missing value is null)."""
KEY = ["seed", "strategy"]
TABLE = "trials.parquet"
SETTINGS = "campaign.json"


class CampaignStore:
    """The results of one campaign directory."""

    def __init__(self, out_dir: Path):
        self.out_dir = Path(out_dir)
        self.parts_dir = self.out_dir / "parts"
        self.table_path = self.out_dir / TABLE
        self._serial = 0

    def check_settings(self, settings: dict) -> None:
        """Records the settings, or raises ValueError if the directory holds other ones.

        ``strategies`` (name -> override) may grow: a run may add strategies or run a subset,
        but a name must keep its override."""
        path = self.out_dir / SETTINGS
        merged = dict(settings)
        if path.exists():
            old = json.loads(path.read_text())
            keys = (set(settings) | set(old)) - {"strategies"}
            changed = sorted(k for k in keys if old.get(k) != settings.get(k))
            strategies = dict(old.get("strategies", {}))
            changed += sorted(
                f"strategy {name}"
                for name, overrides in settings.get("strategies", {}).items()
                if strategies.get(name, overrides) != overrides
            )
            if changed:
                raise ValueError(
                    f"{self.out_dir} holds a campaign with other settings ({', '.join(changed)}); "
                    "use another --out or the same settings to resume it"
                )
            strategies.update(settings.get("strategies", {}))
            merged["strategies"] = strategies
            if merged == old:
                return
        self.out_dir.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(merged, indent=2, sort_keys=True) + "\n")
        os.replace(tmp, path)

    def _part_paths(self) -> list[Path]:
        return sorted(self.parts_dir.glob("part-*.parquet")) if self.parts_dir.exists() else []

    def read_table(self) -> pa.Table:
        """Every row on disk (the table, then the parts in the order written), the newest row
        of each (seed, strategy), sorted by strategy and seed."""
        paths = ([self.table_path] if self.table_path.exists() else []) + self._part_paths()
        if not paths:
            return SCHEMA.empty_table()
        table = pa.concat_tables([pq.read_table(p, schema=SCHEMA) for p in paths])
        keys = list(zip(table["seed"].to_pylist(), table["strategy"].to_pylist(), strict=True))
        last = {key: i for i, key in enumerate(keys)}
        order = sorted(last, key=lambda key: (key[1], key[0]))
        return table.take(pa.array([last[key] for key in order], pa.int64()))

    def read(self) -> pd.DataFrame:
        """read_table() as a DataFrame."""
        return self.read_table().to_pandas()

    def done(self, *, retry_errors: bool = False) -> set[tuple[int, str]]:
        """The (seed, strategy) pairs with a row (without the error rows if retry_errors)."""
        rows = self.read()
        if retry_errors:
            rows = rows[rows["verdict"] != "error"]
        return {(int(s), str(k)) for s, k in zip(rows["seed"], rows["strategy"], strict=True)}

    def append(self, rows: list[dict]) -> None:
        """Writes the rows as one new part (complete on disk or absent)."""
        if not rows:
            return
        self.parts_dir.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist([_row(r) for r in rows], schema=SCHEMA)
        self._serial += 1
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{self._serial:06d}"
        tmp = self.parts_dir / f".{name}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, self.parts_dir / f"{name}.parquet")

    def merge(self) -> pd.DataFrame:
        """Folds the parts into trials.parquet and removes them; returns the table."""
        parts = self._part_paths()
        table = self.read_table()
        if parts or not self.table_path.exists():
            self.out_dir.mkdir(parents=True, exist_ok=True)
            tmp = self.out_dir / f".{TABLE}.tmp"
            pq.write_table(table, tmp)
            os.replace(tmp, self.table_path)
            for part in parts:
                part.unlink()
        return table.to_pandas()


def _row(row: dict) -> dict:
    """A row with every column of the schema (missing ones null)."""
    return {name: row.get(name) for name in SCHEMA.names}


def read_results(path: Path) -> pd.DataFrame:
    """The rows of a campaign directory, or of its trials.parquet (parts included)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist")
    if path.is_dir():
        return CampaignStore(path).read()
    if path.name == TABLE:
        return CampaignStore(path.parent).read()
    return pq.read_table(path, schema=SCHEMA).to_pandas()
