"""A tracker that reads ground truth, behind the laser tracker's port.

It samples the people at the scan rate and reports them in the tracked-object
format (formats.py), in the robot frame R, exactly as the laser tracker does.
It exists to test the SSM chain apart from perception; its optional Gaussian
position noise is deterministic per sample.
"""

import dataclasses as dc

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from systems.formats import (
    NUM_PERSON_FIELDS,
    NUM_TRACK_FIELDS,
    PERSON,
    TRACK,
    TRACK_HEADER,
    pack_tracks,
    tracks_size,
)
from systems.geometry2d import Pose2d


@dc.dataclass
class OracleTracker:
    """Scenario tag !OracleTracker: ground-truth people as tracks.

    latency models what the laser pipeline would add after the scan: the
    scanner's transmission plus the tracker's processing.
    """

    rate_hz: float = 37.5
    latency: float = 0.025
    radius: float = 0.3
    position_noise: float = 0.0
    seed: int = 0
    max_objects: int = 20

    def validate(self, where: str = "tracker") -> None:
        """Raises ValueError naming the offending field."""
        if self.rate_hz <= 0:
            raise ValueError(f"{where}.rate_hz: must be > 0")
        for name in ("latency", "radius", "position_noise"):
            if getattr(self, name) < 0:
                raise ValueError(f"{where}.{name}: must be >= 0")
        if self.max_objects < 1:
            raise ValueError(f"{where}.max_objects: must be >= 1")


def oracle_tracks(
    t: float, people_rows: np.ndarray, X_RW: Pose2d, config: OracleTracker, sample_index: int
) -> np.ndarray:
    """The tracked-objects vector for the people rows (in W) sampled at time t."""
    people_rows = np.asarray(people_rows).reshape(-1, NUM_PERSON_FIELDS)
    people_rows = people_rows[people_rows[:, PERSON["valid"]] > 0.5]
    n = people_rows.shape[0]
    if n > config.max_objects:
        return pack_tracks(t, True, np.zeros((n, NUM_TRACK_FIELDS)), config.max_objects)  # raises
    out = np.zeros(tracks_size(config.max_objects))
    out[:3] = (t, 1.0, n)
    if n:
        # The rows are written in place (formats.pack_tracks' layout), columns by slice.
        body = out[len(TRACK_HEADER) : len(TRACK_HEADER) + n * NUM_TRACK_FIELDS].reshape(
            n, NUM_TRACK_FIELDS
        )
        p_R = X_RW.transform(people_rows[:, _PERSON_XY])
        v_R = X_RW.rotate(people_rows[:, _PERSON_VXY])
        if config.position_noise > 0:
            rng = np.random.default_rng([config.seed, sample_index])
            p_R = p_R + rng.normal(0.0, config.position_noise, p_R.shape)
        variance = max(config.position_noise, 1e-3) ** 2
        body[:, TRACK["valid"]] = 1.0
        body[:, TRACK["id"]] = people_rows[:, PERSON["id"]]
        body[:, _TRACK_XY] = p_R
        body[:, _TRACK_VXY] = v_R
        body[:, TRACK["radius"]] = config.radius
        body[:, TRACK["stamp"]] = t
        body[:, TRACK["var_x"]] = variance
        body[:, TRACK["var_y"]] = variance
        body[:, _TRACK_VAR_V] = variance * config.rate_hz**2
    return out


# Adjacent fields, written by slice.
_PERSON_XY = [PERSON["x"], PERSON["y"]]
_PERSON_VXY = [PERSON["vx"], PERSON["vy"]]
_TRACK_XY = slice(TRACK["x"], TRACK["y"] + 1)
_TRACK_VXY = slice(TRACK["vx"], TRACK["vy"] + 1)
_TRACK_VAR_V = slice(TRACK["var_vx"], TRACK["var_vy"] + 1)
assert TRACK["y"] == TRACK["x"] + 1 and TRACK["vy"] == TRACK["vx"] + 1
assert TRACK["var_vy"] == TRACK["var_vx"] + 1


class OracleTrackerSystem(LeafSystem):
    """Samples ground-truth people into tracked objects.

    .. pydrake_system::

        name: OracleTrackerSystem
        input_ports:
        - people
        output_ports:
        - tracked_objects

    ``tracked_objects`` is a state output updated at rate_hz; its stamp is the
    sample time. Downstream latency is added by the diagram builder.
    """

    def __init__(self, config: OracleTracker, max_people: int, X_RW: Pose2d | None = None):
        super().__init__()
        config.validate()
        self._config = config
        self._X_RW = X_RW or Pose2d()
        self._people = self.DeclareVectorInputPort("people", max_people * NUM_PERSON_FIELDS)
        initial = np.zeros(tracks_size(config.max_objects))  # stamp 0, unhealthy
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / config.rate_hz, 0.0, self._Update)
        self.DeclareStateOutputPort("tracked_objects", self._state)

    def _Update(self, context, discrete_state):
        t = context.get_time()
        index = round(t * self._config.rate_hz)
        tracks = oracle_tracks(t, self._people.Eval(context), self._X_RW, self._config, index)
        discrete_state.get_mutable_vector(self._state).SetFromVector(tracks)
