"""Lanes: the batch engine's layout of N flights in numpy arrays (a convention both floors share, no physics).

One lane per flight, and the lane axis is always an array's **last** axis: a per-flight number is an ``(N,)``
array, a per-flight vector a tuple of ``(N,)`` arrays (component-major) or a ``(k, N)`` array. Flights that stop
(diverged, crashed) are dropped from every array with :meth:`Lanes.keep`, so they cost nothing afterwards.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def take(value, lanes: np.ndarray):
    """``value`` restricted to the lanes ``lanes`` (integer indices): an array along its last axis; tuples,
    NamedTuples and dicts item by item; lists (one item per lane) by lane; objects with a ``keep(lanes)`` method
    (:class:`Lanes`) in place; anything else is a constant shared by every lane and stays."""
    if isinstance(value, np.ndarray):
        return value[..., lanes]
    if isinstance(value, tuple):
        items = [take(v, lanes) for v in value]
        return type(value)(*items) if hasattr(value, "_fields") else tuple(items)
    if isinstance(value, list):
        return [value[i] for i in lanes]
    if isinstance(value, dict):
        return {k: take(v, lanes) for k, v in value.items()}
    keep = getattr(value, "keep", None)
    if callable(keep):  # a Lanes object, or anything else that keeps its own lanes
        keep(lanes)
    return value


class Lanes:
    """Mixin: :meth:`keep` restricts every attribute named in ``_LANES`` to the given lanes."""

    _LANES: tuple[str, ...] = ()

    def keep(self, lanes: np.ndarray) -> None:
        for name in self._LANES:
            setattr(self, name, take(getattr(self, name), lanes))


def stack(values: Sequence):
    """One value per flight -> lanes: floats to an ``(N,)`` array, tuples to a tuple of ``(N,)`` arrays."""
    first = values[0]
    if isinstance(first, tuple):
        return tuple(np.array(col, dtype=float) for col in zip(*values))
    return np.array(values, dtype=float)


__all__ = ["Lanes", "take", "stack"]
