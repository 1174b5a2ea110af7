"""Exceptions raised by tigrain. Every message names what was wrong and what to do."""

from __future__ import annotations


class TigrainError(Exception):
    """Base of every error tigrain raises on purpose."""


class SceneError(TigrainError, ValueError):
    """A scene file or override is invalid: names the key, the value and what is allowed
    (``message`` replaces that sentence where the fault is not a key's value: a missing
    file, an override without ``=``)."""

    def __init__(self, key: str, value: object, allowed: str, message: str | None = None):
        self.key, self.value, self.allowed = key, value, allowed
        super().__init__(message or f"scene key '{key}' = {value!r}: {allowed}")


class SimulationError(TigrainError, RuntimeError):
    """A run that cannot go on (NaN, a grain leaving the domain, a deep overlap, overflow).

    ``scene_index`` is the batch index of the scene that stopped, where one did (a batch
    of scenes stops at the first failure of any of them)."""

    def __init__(self, message: str, scene_index: int | None = None):
        super().__init__(message)
        self.scene_index = scene_index

    def __reduce__(self):  # keeps scene_index through pickling (worker processes)
        return (type(self), (str(self), self.scene_index))


class RecordingError(TigrainError):
    """A recording cannot be written or read (bad path, wrong schema version, corrupt file)."""
