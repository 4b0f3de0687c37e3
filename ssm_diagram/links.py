"""Transport latencies as explicit delay lines (NISTIR 7851 Fig. 2).

Every simulated link (scan transmission, tracker processing, robot position
reports, the command link) is a ``DiscreteTimeDelay`` sampled every
``delay_resolution`` seconds. A line is primed with its source's initial value
(not zeros), so a zero vector never reads as a fresh message at t = 0.
"""

import numpy as np
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import DiscreteTimeDelay


class DelayLines:
    """The delay lines of one diagram, and how to prime them."""

    def __init__(self, builder: DiagramBuilder, resolution: float):
        self._builder = builder
        self.resolution = resolution
        self._lines: list[tuple[DiscreteTimeDelay, OutputPort]] = []
        self._latencies: dict[str, float] = {}

    def __len__(self) -> int:
        return len(self._lines)

    def steps(self, latency: float) -> int:
        return round(latency / self.resolution)

    def add(self, port: OutputPort, latency: float, name: str) -> OutputPort:
        """`port` delayed by `latency` seconds (the port itself if that rounds to 0 steps)."""
        steps = self.steps(latency)
        if steps == 0:
            return port
        delay = self._builder.AddNamedSystem(
            name, DiscreteTimeDelay(self.resolution, steps, port.size())
        )
        self._builder.Connect(port, delay.get_input_port())
        self._lines.append((delay, port))
        self._latencies[name] = steps * self.resolution
        return delay.get_output_port()

    def latencies(self) -> dict[str, float]:
        """Line name → its realised latency (s)."""
        return dict(self._latencies)

    def prime(self, root_context) -> None:
        """Fills each line with its source's initial value."""
        for delay, source in self._lines:
            initial = source.Eval(source.get_system().GetMyContextFromRoot(root_context))
            state = delay.GetMyMutableContextFromRoot(
                root_context
            ).get_mutable_discrete_state_vector()
            state.SetFromVector(np.tile(initial, state.size() // initial.size))
