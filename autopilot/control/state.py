"""Dynamic state of the controller's parts, exported and imported by name (live gain changes).

A part lists the attributes that carry over from one tick to the next in ``STATE`` and the parts it holds in
``PARTS``. :meth:`Stateful.export_state` gives the whole tree as plain values; :meth:`Stateful.import_state`
puts it into a part built alike — the same structure with other gains — so a parameter change rebuilds the
controller without restarting its observers, adaptive gains, integrals or command filters. A tree that does
not fit raises :class:`StateMismatch`.
"""

from __future__ import annotations

from typing import Any


class StateMismatch(ValueError):
    """An exported state does not fit the part it is imported into (another controller or structure)."""


class Stateful:
    STATE: tuple[str, ...] = ()
    PARTS: tuple[str, ...] = ()

    def export_state(self) -> dict[str, Any]:
        out: dict[str, Any] = {"type": type(self).__name__}
        for name in self.STATE:
            out[name] = getattr(self, name)
        for name in self.PARTS:
            part = getattr(self, name)
            out[name] = [p.export_state() for p in part] if isinstance(part, (list, tuple)) else part.export_state()
        return out

    def import_state(self, state: dict[str, Any]) -> None:
        """Take ``state`` (from :meth:`export_state` of a part built alike); the whole tree is checked first, so a
        state that does not fit changes nothing."""
        self.check_state(state)
        self._apply_state(state)

    def check_state(self, state: dict[str, Any]) -> None:
        """Raise :class:`StateMismatch` unless ``state`` fits this part, all the way down."""
        if not isinstance(state, dict) or state.get("type") != type(self).__name__:
            got = state.get("type") if isinstance(state, dict) else type(state).__name__
            raise StateMismatch(f"{type(self).__name__}: cannot take the state of a {got}")
        missing = [n for n in (*self.STATE, *self.PARTS) if n not in state]
        if missing:
            raise StateMismatch(f"{type(self).__name__}: state lacks {', '.join(missing)}")
        for name in self.PARTS:
            part, sub = getattr(self, name), state[name]
            if isinstance(part, (list, tuple)):
                if len(part) != len(sub):
                    raise StateMismatch(f"{type(self).__name__}.{name}: {len(sub)} parts for {len(part)}")
                for p, s in zip(part, sub):
                    p.check_state(s)
            else:
                part.check_state(sub)

    def _apply_state(self, state: dict[str, Any]) -> None:
        for name in self.STATE:
            setattr(self, name, state[name])
        for name in self.PARTS:
            part, sub = getattr(self, name), state[name]
            if isinstance(part, (list, tuple)):
                for p, s in zip(part, sub):
                    p._apply_state(s)
            else:
                part._apply_state(sub)


__all__ = ["Stateful", "StateMismatch"]
