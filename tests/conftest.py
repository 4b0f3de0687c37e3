"""Shared fixtures: the robot kinematics and one finished full-length static trial.

The full §9 static trial (50 simulated seconds) is the most expensive thing the
tests do, so it runs once per session, with its outputs written to a temporary
directory, and every trial test reads the same result.

`make test` runs the suite in parallel worker processes (pytest-xdist, one test
file per worker at a time, so a module's or the session's fixtures are built
once per worker that runs the file's tests). The workers share the numba cache
next to the sources. Numba writes each cache file whole, but adding a kernel's
specialization reads the kernel's index, picks the first free data-file number
and writes both back: two processes adding *different* specializations of one
kernel at the same moment can pick the same number, and the index then names
one's compiled code for the other's argument types. `_serialise_numba_cache_saves`
makes that step exclusive between the pytest processes of a run (an flock on the
cache directory); a kernel compiled in a subprocess a test starts is not covered.
"""

import dataclasses as dc
import fcntl
import os
from pathlib import Path

from numba.core import caching
import numpy as np
import pytest

from experiments.trial import run_trial
from hardware import auth
import robot_models
from ssm_diagram.models import make_robot_plant
from ssm_diagram.scenario import Scenario, load_scenario
from systems.robot_kinematics import RobotKinematics


def _serialise_numba_cache_saves() -> None:
    """Makes numba's add-an-entry step (load the index, number the data file, write both)
    exclusive between processes, with an flock on the cache directory."""
    save = caching.IndexDataCacheFile.save
    if getattr(save, "serialised", False):
        return

    def locked_save(self, key, data):
        fd = os.open(self._cache_path, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)  # released when fd is closed
            save(self, key, data)
        finally:
            os.close(fd)

    locked_save.serialised = True
    caching.IndexDataCacheFile.save = locked_save


_serialise_numba_cache_saves()


@pytest.fixture(scope="session")
def kinematics() -> RobotKinematics:
    """Kinematics of a robot-only plant."""
    return RobotKinematics(make_robot_plant())


@pytest.fixture(scope="session")
def nominal_q() -> np.ndarray:
    """The nominal posture at rail = 0, in the plant's joint order."""
    return np.array([robot_models.NOMINAL_ARM_POSITIONS[name] for name in robot_models.JOINT_NAMES])


@dc.dataclass
class FinishedTrial:
    """A trial that has run, with the scenario it ran and its output directory."""

    scenario: Scenario
    summary: dict
    series: dict
    out_dir: Path


@pytest.fixture(scope="session")
def command_key_file(tmp_path_factory) -> str:
    """A fresh command key (hardware/auth.py) for diagrams with an LCM robot."""
    path = tmp_path_factory.mktemp("keys") / "ssm_command.key"
    auth.generate_key(path)
    return str(path)


def _finished(name: str, tmp_path_factory) -> FinishedTrial:
    scenario = load_scenario(name)
    out_dir = tmp_path_factory.mktemp(name)
    result = run_trial(scenario, out_dir=out_dir)
    return FinishedTrial(
        scenario=scenario, summary=result.summary, series=result.series, out_dir=out_dir
    )


@pytest.fixture(scope="session")
def static_trial(tmp_path_factory) -> FinishedTrial:
    """The §9 static trial through the oracle tracker (the SSM chain apart from perception)."""
    return _finished("static_iso13855_oracle", tmp_path_factory)


@pytest.fixture(scope="session")
def laser_static_trial(tmp_path_factory) -> FinishedTrial:
    """The shipped static_iso13855 trial (laser tracker), as `make demo` runs it."""
    return _finished("static_iso13855", tmp_path_factory)
