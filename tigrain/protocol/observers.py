"""What a simulation tells the world: snapshots and measurements handed to observers.

The engine never imports rerun or ``analysis``: a :class:`~tigrain.protocol.simulation.Simulation`
calls its observer's ``on_*`` methods with numpy snapshots and per-scene measurements (SI
units), and whoever records or tests them implements those it needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Snapshot", "Observer", "SampleLog", "Fanout"]


@dataclass
class Snapshot:
    """State of one scene at one instant (SI units, numpy arrays)."""

    time: float
    pos: np.ndarray  # (N, 2) m
    angle: np.ndarray  # (N,) rad
    vel: np.ndarray  # (N, 3) m/s, m/s, rad/s
    sleeper_y: float | None  # bottom face, m
    contact_pairs: np.ndarray  # (M, 2) int: owner grain, other id (N + k for boundaries)
    contact_points: np.ndarray  # (M, 2) m
    contact_fn: np.ndarray  # (M,) N
    contact_ft: np.ndarray  # (M,) N
    contact_age: np.ndarray  # (M,) s
    contact_depth: np.ndarray  # (M,) m


class Observer:
    """Receives what a run measures; every method is optional."""

    def on_phase(self, s: int, phase: str, info: dict) -> None: ...

    def on_frame(self, s: int, timeline: str, t: float, snap: Snapshot) -> None: ...

    def on_samples(self, s: int, timeline: str, samples: dict[str, np.ndarray]) -> None: ...

    def on_cycles(self, s: int, n: np.ndarray, values: dict[str, np.ndarray]) -> None: ...

    def on_openings(self, s: int, t: np.ndarray, pos: np.ndarray, pairs: np.ndarray,
                    ) -> None: ...

    def on_progress(self, done: float, total: float, info: dict) -> None: ...


class SampleLog(Observer):
    """Keeps every scene's samples on one timeline (``"time"``: loading; ``None``: none)
    and its cycle values in memory."""

    def __init__(self, n_scenes: int = 1, timeline: str | None = "time"):
        self.timeline = timeline
        self.rows: list[list[dict[str, np.ndarray]]] = [[] for _ in range(n_scenes)]
        self.cycle_rows: list[list[dict[str, np.ndarray]]] = [[] for _ in range(n_scenes)]

    def on_samples(self, s: int, timeline: str, samples: dict[str, np.ndarray]) -> None:
        if timeline == self.timeline:
            self.rows[s].append(samples)

    def on_cycles(self, s: int, n: np.ndarray, values: dict[str, np.ndarray]) -> None:
        self.cycle_rows[s].append({"n": n, **values})

    def channels(self, s: int = 0) -> dict[str, np.ndarray]:
        """Scene ``s``'s samples so far, one array per channel."""
        return self._joined(self.rows[s], f"scene {s} has no samples on '{self.timeline}' yet")

    def cycles(self, s: int = 0) -> dict[str, np.ndarray]:
        """Scene ``s``'s cycle values so far (``"n"``: the cycle numbers), one array each."""
        return self._joined(self.cycle_rows[s], f"scene {s} has no cycles yet")

    @staticmethod
    def _joined(rows: list[dict[str, np.ndarray]], empty: str) -> dict[str, np.ndarray]:
        if not rows:
            raise ValueError(empty)
        return {k: np.concatenate([np.atleast_1d(r[k]) for r in rows]) for k in rows[0]}



class Fanout(Observer):
    """Calls several observers in turn."""

    def __init__(self, *observers):
        self.observers = [o for o in observers if o is not None]

    def __getattribute__(self, name):
        if name.startswith("on_"):
            obs = object.__getattribute__(self, "observers")

            def call(*args, **kwargs):
                for o in obs:
                    getattr(o, name)(*args, **kwargs)
            return call
        return object.__getattribute__(self, name)
