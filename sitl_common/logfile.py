"""Log files that can fail without failing their process (both processes: CSV logs, tlogs, summaries).

A full disk, a removed directory or a read-only mount must never stop a flight: :class:`LogFile` turns any
error of its file (open, write, flush, close) into one warning line, after which that log is *disabled*
(further writes are dropped, silently) and everything else goes on. :meth:`LogFile.close` never raises.

- :class:`LogFile` — the guarded file (text or binary).
- :class:`CsvLog` — a buffered CSV writer on a :class:`LogFile`: header row, then rows of numbers, written
  every ``flush_rows`` rows. Rows are either formatted when appended (``eager``; a %-format with integer
  columns first, as the autopilot's per-tick log wants: each row costs its share right after the reply) or
  stored and formatted in :meth:`CsvLog.idle` (the plant formats while the autopilot computes).
  Subclasses turn their stored items into rows in :meth:`CsvLog._row`.
- :func:`write_json` — a summary file, written whole or not at all (temporary file + rename).

``emit`` receives the one warning line (without a process prefix); the default prints it to stderr.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

Emit = Callable[[str], None]


def stderr_emit(line: str) -> None:
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError):  # stderr gone too: stay quiet, keep flying
        pass


def _reason(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return f"{type(exc).__name__}: {exc}"


class LogFile:
    """A file opened for writing whose first error disables it with one warning line (never raises)."""

    def __init__(self, path: str | Path, *, binary: bool = False, emit: Emit | None = None,
                 buffering: int = -1) -> None:
        self.path = Path(path)
        self._emit = emit or stderr_emit
        self.error: str | None = None  # why the log was disabled (None: active)
        self._file: Any = None
        try:
            if binary:
                self._file = open(self.path, "wb", buffering=buffering)
            else:
                self._file = open(self.path, "w", encoding="ascii", newline="", buffering=buffering)
        except Exception as exc:  # noqa: BLE001 - a log must never stop the flight
            self.fail("cannot open", exc)

    @property
    def active(self) -> bool:
        return self._file is not None

    def fail(self, what: str, exc: BaseException) -> None:
        """Disable the log because of ``exc`` (one warning line naming ``what`` failed)."""
        self.error = f"{what}: {_reason(exc)}"
        file, self._file = self._file, None
        if file is not None:
            try:
                file.close()  # flushes what it can; the descriptor is closed even if that fails
            except Exception:  # noqa: BLE001
                pass
        self._emit(f"warning: log {self.path.name} disabled ({self.error}); the flight goes on without it")

    def write(self, data: str | bytes) -> bool:
        """Write ``data``; → False if the log is (now) disabled."""
        if self._file is None:
            return False
        try:
            self._file.write(data)
            return True
        except Exception as exc:  # noqa: BLE001
            self.fail("write failed", exc)
            return False

    def flush(self) -> None:
        if self._file is not None:
            try:
                self._file.flush()
            except Exception as exc:  # noqa: BLE001
                self.fail("write failed", exc)

    def close(self) -> None:
        """Flush and close; an error is reported like a write error. Never raises; idempotent."""
        if self._file is None:
            return
        try:
            self._file.flush()
        except Exception as exc:  # noqa: BLE001
            self.fail("write failed", exc)
            return
        file, self._file = self._file, None
        try:
            file.close()
        except Exception as exc:  # noqa: BLE001
            self._file = None
            self.error = f"close failed: {_reason(exc)}"
            self._emit(f"warning: log {self.path.name}: {self.error}")


class CsvLog:
    """A buffered CSV log: header row, then rows of numbers; written every ``flush_rows`` rows and on close.

    ``eager`` (with ``float_format``, e.g. ``"%.9g"``, and ``n_int_columns`` integer columns first, ``%d``):
    :meth:`append` formats the row at once. Otherwise :meth:`append` only stores the item and :meth:`idle`
    formats the stored items (``",".join(map(str, row))``: exact float text) and writes when ``flush_rows``
    lines wait; an item left unformatted for ``4 · flush_rows`` appends is formatted there (memory bounded).
    Any error — of the file or of a row — disables the log with one warning line (:class:`LogFile`).
    """

    def __init__(self, path: str | Path, columns: Sequence[str], flush_rows: int = 1000, *, eager: bool = False,
                 float_format: str | None = None, n_int_columns: int = 0, emit: Emit | None = None) -> None:
        self.path = Path(path)
        self.columns = tuple(columns)
        self._n_columns = len(self.columns)
        self._flush_rows = max(1, int(flush_rows))
        self._eager = eager
        self._format = None
        if float_format is not None:
            self._format = ",".join(["%d"] * n_int_columns + [float_format] * (self._n_columns - n_int_columns)) + "\n"
        self._raw: list[Any] = []
        self._lines: list[str] = []
        self.rows = 0
        self._file = LogFile(self.path, emit=emit)
        self._file.write(",".join(self.columns) + "\n")

    @property
    def active(self) -> bool:
        return self._file.active

    def _row(self, item: Any) -> Sequence[float | int]:
        """The row of a stored item (subclasses store cheaper ingredients)."""
        return item

    def _line(self, item: Any) -> str:
        row = self._row(item)
        if len(row) != self._n_columns:
            raise ValueError(f"row has {len(row)} values, header has {self._n_columns}")
        return self._format % tuple(row) if self._format is not None else ",".join(map(str, row)) + "\n"

    def append(self, item: Any) -> None:
        if not self._file.active:
            return
        self.rows += 1
        if self._eager:
            try:
                self._lines.append(self._line(item))
            except Exception as exc:  # noqa: BLE001 - a bad row disables the log, never the flight
                self._file.fail("bad row", exc)
                return
            if len(self._lines) >= self._flush_rows:
                self._write()
            return
        self._raw.append(item)
        if len(self._raw) > 4 * self._flush_rows:  # idle() not called: keep memory bounded
            self.idle()

    def idle(self) -> None:
        """Format the stored items; write when ``flush_rows`` lines are waiting."""
        if self._raw:
            raw, self._raw = self._raw, []
            if not self._file.active:
                return
            try:
                self._lines.extend(map(self._line, raw))
            except Exception as exc:  # noqa: BLE001
                self._file.fail("bad row", exc)
                return
        if len(self._lines) >= self._flush_rows:
            self._write()

    def _write(self) -> None:
        if self._lines:
            self._file.write("".join(self._lines))
            self._lines.clear()

    def flush(self) -> None:
        self.idle()
        self._write()
        self._file.flush()

    def close(self) -> None:
        """Write what is left and close; never raises."""
        if self._file.active:
            self.flush()
        self._file.close()
        self._raw.clear()
        self._lines.clear()

    def __enter__(self) -> "CsvLog":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def write_json(path: str | Path, data: Any, emit: Emit | None = None) -> bool:
    """Write ``data`` as indented JSON, whole or not at all (a temporary file renamed over ``path``).

    → True if written. An error (full disk, …) leaves no partial file and gives one warning line."""
    path = Path(path)
    in_place = path.exists() and not path.is_file()  # a device or a pipe: written to, never renamed over
    tmp = path if in_place else path.with_name(path.name + ".tmp")
    try:
        text = json.dumps(data, indent=2, sort_keys=True) + "\n"
        with open(tmp, "w", encoding="ascii") as fh:
            fh.write(text)
        if not in_place:
            os.replace(tmp, path)
        return True
    except Exception as exc:  # noqa: BLE001 - the summary must never stop the exit
        if not in_place:
            try:
                tmp.unlink()
            except OSError:
                pass
        (emit or stderr_emit)(f"warning: cannot write {path.name} ({_reason(exc)})")
        return False


__all__ = ["LogFile", "CsvLog", "write_json", "stderr_emit", "Emit"]
