"""The parameter file: any content read without a traceback, writes durable and off the control loop.

Format ``{"format": "fxt-sitl parameters", "version": 1, "params": {ID: number}}`` (docs/gcs-protocols.md).
:func:`read_values` turns whatever the file holds into the ``params`` table or a one-line reason;
:class:`ParamFile` writes atomically (temp file in the same directory, fsync, ``os.replace``, directory fsync)
on a writer thread, keeps a file it could not use whole aside as ``<file>.bad`` before the first write over
it, and removes temp files a killed process left behind.
"""

from __future__ import annotations

import collections
import json
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable

FORMAT = "fxt-sitl parameters"
VERSION = 1
MAX_BYTES = 1 << 20  # a parameter file is a few kB; anything larger is not one


def read_values(path: str | os.PathLike) -> tuple[dict[str, Any] | None, str]:
    """``(params table, "")``; ``({}, "")`` when there is no file; ``(None, reason)`` when it is unusable."""
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_BYTES + 1)
    except FileNotFoundError:
        return {}, ""
    except OSError as exc:
        return None, f"cannot read it ({exc.strerror or exc})"
    if len(data) > MAX_BYTES:
        return None, f"larger than {MAX_BYTES} bytes"
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        return None, f"not UTF-8 text (byte {exc.start})"
    try:
        doc = json.loads(text)
    except RecursionError:
        return None, "not JSON (nested too deeply)"
    except ValueError as exc:  # JSONDecodeError, and integers past the interpreter's digit limit
        return None, f"not JSON ({str(exc).splitlines()[0][:100]})"
    if not isinstance(doc, dict) or not isinstance(doc.get("params"), dict):
        return None, "no 'params' table"
    return doc["params"], ""


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class ParamFile:
    """One parameter file. :meth:`load` once at start; :meth:`submit` a table to be written by the writer
    thread (a newer table replaces one still waiting: writes coalesce), :meth:`completed` says which
    submission has been written (or has failed, warned); :meth:`flush` waits; :meth:`close` stops the thread.

    ``warn(text)`` gets one line per event: the file kept aside, the first failed write of a run of failures,
    the write that works again. Write times (ms) are kept in :attr:`write_ms` (the last 1000).
    """

    def __init__(self, path: str | os.PathLike, warn: Callable[[str], None]):
        self.path = Path(path)
        self._warn = warn
        self._keep_aside = ""  # why the file on disk goes to <file>.bad before it is first overwritten
        self._aside_announced = False
        self._cond = threading.Condition()
        self._pending: tuple[int, dict] | None = None
        self._submitted = 0
        self._completed = 0
        self._closing = False
        self._thread: threading.Thread | None = None
        self._failing = False
        self.write_ms: collections.deque[float] = collections.deque(maxlen=1000)
        self.counters = {"writes": 0, "failures": 0, "kept_aside": 0, "temp_removed": 0}

    @property
    def bad_path(self) -> Path:
        return self.path.with_name(self.path.name + ".bad")

    # -- reading ------------------------------------------------------------------------------------
    def load(self) -> dict[str, Any]:
        """The saved table ({} when absent or unusable: warned, and the file is kept aside at the first write)."""
        self._remove_temp_files()
        values, why = read_values(self.path)
        if values is None:
            self._warn(f"{self.path}: ignored, {why}; kept as {self.bad_path.name} before it is overwritten")
            self.keep_aside(why, announced=True)
            return {}
        return values

    def keep_aside(self, why: str, *, announced: bool = False) -> None:
        """Move the file on disk to ``<file>.bad`` before it is next overwritten (some of it was not applied);
        ``announced``: a warning said so already (the move itself then adds no line)."""
        if not self._keep_aside:
            self._keep_aside, self._aside_announced = why, announced

    def _temp_prefix(self) -> str:
        return f".{self.path.name}."

    def _remove_temp_files(self) -> None:
        try:
            names = os.listdir(self.path.parent if str(self.path.parent) else ".")
        except OSError:
            return
        for name in names:
            if name.startswith(self._temp_prefix()) and name.endswith(".tmp"):
                try:
                    os.unlink(self.path.parent / name)
                    self.counters["temp_removed"] += 1
                except OSError:
                    pass

    # -- writing ------------------------------------------------------------------------------------
    def write(self, values: dict[str, Any]) -> bool:
        """Write ``values`` now (the caller's thread); False (warned) when it could not be saved."""
        t0 = time.perf_counter()
        try:
            self._write(values)
        except Exception as exc:  # OSError (full disk, read-only, no directory); anything else must not stop us
            self.counters["failures"] += 1
            if not self._failing:
                why = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
                self._warn(f"{self.path}: could not save ({why}); values applied for this run only")
            self._failing = True
            return False
        self.write_ms.append((time.perf_counter() - t0) * 1e3)
        self.counters["writes"] += 1
        if self._failing:
            self._warn(f"{self.path}: saved again")
        self._failing = False
        return True

    def _write(self, values: dict[str, Any]) -> None:
        directory = self.path.parent
        directory.mkdir(parents=True, exist_ok=True)
        if self._keep_aside:
            try:
                os.replace(self.path, self.bad_path)
                self.counters["kept_aside"] += 1
                if not self._aside_announced:
                    self._warn(f"{self.path}: previous file kept as {self.bad_path.name} ({self._keep_aside})")
            except FileNotFoundError:
                pass
            self._keep_aside = ""
        text = json.dumps({"format": FORMAT, "version": VERSION, "params": values}, indent=1, sort_keys=True)
        fd, tmp = tempfile.mkstemp(prefix=self._temp_prefix(), suffix=".tmp", dir=directory)
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(text + "\n")
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise
        _fsync_dir(directory)  # the rename itself survives a crash

    def submit(self, values: dict[str, Any]) -> int:
        """Hand ``values`` (copied) to the writer thread; returns its ticket for :meth:`completed`."""
        with self._cond:
            self._submitted += 1
            self._pending = (self._submitted, dict(values))
            if self._thread is None and not self._closing:
                self._thread = threading.Thread(target=self._run, name=f"params-{self.path.name}", daemon=True)
                self._thread.start()
            self._cond.notify_all()
            return self._submitted

    @property
    def completed(self) -> int:
        """The newest ticket written (or failed): every submission up to it is done."""
        return self._completed

    def flush(self, timeout_s: float = 5.0) -> bool:
        """Wait until every submission so far is done; False on timeout."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            target = self._submitted
            if self._thread is None and self._pending is not None:  # closed: write it here
                ticket, values = self._pending
                self._pending = None
                self.write(values)
                self._completed = ticket
            while self._completed < target:
                left = deadline - time.monotonic()
                if left <= 0 or not self._cond.wait(left):
                    return self._completed >= target
        return True

    def close(self, timeout_s: float = 5.0) -> None:
        """Write what is waiting, then stop the writer thread."""
        self.flush(timeout_s)
        with self._cond:
            self._closing = True
            thread, self._thread = self._thread, None
            self._cond.notify_all()
        if thread is not None:
            thread.join(timeout_s)

    def _run(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and not self._closing:
                    self._cond.wait()
                if self._pending is None:
                    return
                ticket, values = self._pending
                self._pending = None
            self.write(values)
            with self._cond:
                self._completed = ticket
                self._cond.notify_all()

    def stats(self) -> dict:
        ms = sorted(self.write_ms)
        return {**self.counters, "write_ms_p50": ms[len(ms) // 2] if ms else None,
                "write_ms_max": ms[-1] if ms else None}


__all__ = ["ParamFile", "read_values", "FORMAT", "VERSION", "MAX_BYTES"]
