"""A flight log's columns defined once: groups of named columns, each read from the row's item by one getter.

Both processes describe their CSV logs with a :class:`LogLayout` (``plant.csv``: sitl_plant/flightlog.py,
``autopilot.csv``: autopilot/flightlog.py). The same layout gives

- :meth:`LogLayout.row` — one tick's row (what the CSV writer formats), and
- :meth:`LogLayout.table` — whole columns for many ticks at once, reading only the groups that hold the columns
  asked for (the in-process runner keeps its ticks in memory and builds the same table the CSV would give),

so a column's meaning lives in one place whichever runner flew. A getter returns a tuple (a 1-tuple for a
single column); ``nan`` where a value is absent. A group may also name the attribute ``path`` its values sit at
(``"command.diagnostics.z1"``): :meth:`LogLayout.table` then reads them with ``operator.attrgetter`` at C speed,
falling back to the getter when an item lacks it (an absent part, NaN in the row).
"""

from __future__ import annotations

from itertools import chain
from operator import attrgetter
from typing import Any, Callable, Iterable, Sequence

import numpy as np

NAN = float("nan")


class Group:
    """Columns ``names`` of one item, all read by ``get(item) -> tuple`` (of ``len(names)`` numbers); ``path``:
    where those numbers are when the item has them all (a sequence of ``len(names)``, or one number)."""

    __slots__ = ("names", "get", "path")

    def __init__(self, names: Sequence[str], get: Callable[[Any], tuple] | None = None, path: str | None = None):
        self.names = tuple(names)
        self.path = attrgetter(path) if path else None
        if get is None:  # every item has the path: read it there (a 1-tuple for one column)
            if self.path is None:
                raise ValueError("a log column group needs a getter or a path")
            get = self.path if len(self.names) > 1 else (lambda item, at=self.path: (at(item),))
        self.get = get

    def values(self, items: Sequence[Any]) -> Iterable[float]:
        """The group's numbers over ``items``, flattened."""
        if self.path is not None:
            try:
                got = list(map(self.path, items))
                return got if len(self.names) == 1 else list(chain.from_iterable(got))
            except (AttributeError, TypeError):  # an absent part somewhere: the getter knows its NaNs
                pass
        return chain.from_iterable(map(self.get, items))


class LogLayout:
    """The ordered groups of one log; ``n_int`` leading columns are integers (formatted with %d)."""

    def __init__(self, groups: Sequence[Group], n_int: int = 0):
        self.groups = tuple(groups)
        self.columns = tuple(n for g in self.groups for n in g.names)
        self.n_int = n_int
        self._getters = tuple(g.get for g in self.groups)
        if len(set(self.columns)) != len(self.columns):
            raise ValueError("duplicate column names in a log layout")

    def row(self, item: Any) -> tuple:
        """One row of :attr:`columns` for ``item``."""
        return tuple(chain.from_iterable([get(item) for get in self._getters]))

    def table(self, items: Sequence[Any], columns: Iterable[str] | None = None) -> dict[str, np.ndarray]:
        """``{column: float array}`` over ``items`` for ``columns`` (default: all), a group at a time."""
        wanted = set(self.columns if columns is None else columns)
        unknown = wanted.difference(self.columns)
        if unknown:
            raise KeyError(f"no such columns: {', '.join(sorted(unknown))}")
        n = len(items)
        out: dict[str, np.ndarray] = {}
        for g in self.groups:
            if wanted.isdisjoint(g.names):
                continue
            width = len(g.names)
            data = np.fromiter(g.values(items), float, n * width).reshape(n, width)
            for j, name in enumerate(g.names):
                if name in wanted:
                    out[name] = data[:, j]
        return out


__all__ = ["Group", "LogLayout", "NAN"]
