"""Runs a campaign's trials on dask.distributed and stores each row as it arrives.

The trials (seed x strategy, experiments.campaign.trials) are submitted to a Dask cluster:
a ``LocalCluster`` of ``workers`` single-threaded worker processes on this machine, or an
existing cluster at ``scheduler`` (``tcp://host:8786``), whose workers must be able to import
this package. A trial whose worker dies (killed, out of memory) is run again on another worker:
the scheduler reschedules it (up to its ``allowed-failures``), and the task's ``retries`` come
on top. A trial that still cannot finish is recorded as an error row, as is a trial that raises
(experiments.campaign.trials.run_row never does). No trial is dropped.

Rows are flushed to the campaign directory (experiments.campaign.store) every
``flush_every`` rows and on any exit, Ctrl-C included; a campaign started again on the same
directory skips the (seed, strategy) pairs it already holds.
"""

import contextlib
import dataclasses as dc
import logging
from pathlib import Path
import time

try:
    from dask.distributed import Client, LocalCluster, as_completed
except ImportError:  # the package installed without its campaign extra
    Client = LocalCluster = as_completed = None
import pandas as pd

from experiments import cli
from experiments.campaign.scenario_generator import FAMILIES
from experiments.campaign.store import CampaignStore
from experiments.campaign.trials import TrialSpec, base_row, error_columns, run_row
from hardware.command_line import UsageError

RETRIES = 2  # the task's retries, on top of the scheduler's rescheduling of lost workers
FLUSH_EVERY = 8  # rows per part file


@dc.dataclass
class CampaignSettings:
    """What every row of a campaign directory was produced with."""

    duration: float
    tracker: str
    outside_share: float
    strategies: dict[str, str]
    families: list[str] = dc.field(default_factory=lambda: list(FAMILIES))
    """The generator's families, in the order a seed draws from: another list maps the same
    seeds to other cells."""
    scenario: str = ""
    """The scenario the generator starts each trial from (a shipped name or a file; empty:
    the embedded defaults, the NIST cell)."""

    def as_dict(self) -> dict:
        out = dc.asdict(self)
        if not self.scenario:
            del out["scenario"]  # as the directories written before it was a setting
        return out


@dc.dataclass
class CampaignRun:
    """What a run did: the whole table afterwards and this run's share of it."""

    rows: pd.DataFrame
    ran: int
    skipped: int
    wall_seconds: float
    workers: int


def trial_specs(seeds, settings: CampaignSettings, invalid_seeds=frozenset()) -> list[TrialSpec]:
    """Every (seed, strategy) trial, seed-major (so the strategies of a seed run together)."""
    return [
        TrialSpec(
            seed=int(seed),
            strategy=name,
            overrides=overrides,
            duration=settings.duration,
            tracker=settings.tracker,
            outside_share=settings.outside_share,
            invalid=int(seed) in invalid_seeds,
            scenario=settings.scenario,
        )
        for seed in seeds
        for name, overrides in settings.strategies.items()
    ]


@contextlib.contextmanager
def dask_client(workers: int, scheduler: str | None):
    """A client of the cluster at scheduler, or of a new LocalCluster of `workers` processes.

    Raises UsageError when dask.distributed is not installed (the ``campaign`` extra)."""
    if Client is None:
        raise UsageError("ssm-campaign needs dask.distributed: pip install -e '.[campaign]'")
    if scheduler is not None:
        with Client(scheduler, timeout="30s") as client:
            yield client
        return
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def run_campaign(
    out_dir: Path,
    seeds,
    settings: CampaignSettings,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    retry_errors: bool = False,
    flush_every: int = FLUSH_EVERY,
    quiet: bool = True,
    invalid_seeds=frozenset(),
    on_row=None,
) -> CampaignRun:
    """Runs the trials not yet in out_dir; returns the table of all of them.

    on_row(row) is called for each finished row after it is buffered (a progress hook; an
    exception there, KeyboardInterrupt included, ends the run after flushing the buffer).
    invalid_seeds: a test hook, seeds whose generated scenario is made invalid (error rows).
    """
    store = CampaignStore(out_dir)
    store.check_settings(settings.as_dict())
    specs = trial_specs(seeds, settings, frozenset(invalid_seeds))
    done = store.done(retry_errors=retry_errors)
    todo = [s for s in specs if (s.seed, s.strategy) not in done]
    start = time.perf_counter()
    buffer: list[dict] = []
    finished = 0
    n_workers = workers
    try:
        if todo:
            with (
                dask_client(workers, scheduler) as client,
                cli.progress(len(specs), "campaign (trials)", quiet=quiet, unit="trial") as bar,
            ):
                bar.update(len(specs) - len(todo))
                n_workers = len(client.scheduler_info().get("workers", {})) or workers
                futures = {
                    client.submit(
                        run_row, spec, key=f"trial-{spec.seed}-{spec.strategy}", retries=RETRIES
                    ): spec
                    for spec in todo
                }
                for future in as_completed(futures):
                    spec = futures[future]
                    try:
                        row = future.result()
                    except Exception as error:  # noqa: BLE001 - a lost worker is an error row
                        row = base_row(spec) | error_columns(
                            f"worker lost after {RETRIES} retries: {type(error).__name__}: {error}",
                            float("nan"),
                        )
                    future.release()
                    buffer.append(row)
                    finished += 1
                    bar.update(1)
                    if len(buffer) >= flush_every:
                        store.append(buffer)
                        buffer = []
                    if on_row is not None:
                        on_row(row)
    finally:
        store.append(buffer)
        rows = store.merge()
    return CampaignRun(
        rows=rows,
        ran=finished,
        skipped=len(specs) - len(todo),
        wall_seconds=time.perf_counter() - start,
        workers=n_workers,
    )
