"""Nothing lost: the append-only journal of a run's part records (``onejoc-feed``, ``onejoc-campaign``).

A run writes ``OUT/records.jsonl`` as it goes, one JSON object per line, each flushed to the disk (``fsync``) the
moment it is known:

- ``{"kind": "start", "total": N, ...}``: the run's set-up (mode, part, seed, ...), written before the first part;
- ``{"kind": "part", ...}``: one part's record (the fields of :class:`~onejoc_ros.stack.feed.FeedRecord`, without
  the trace) as soon as that part is judged;
- at the end either ``{"kind": "end", "done": N, "total": N}`` or, when the run was interrupted (Ctrl-C, a node
  that exited, an exception), ``{"kind": "stopped", "done": k, "total": N, "after": i, "reason": ...,
  "error": ...}``: what stopped it and after which part.

The summary (``summary.json``) is written after the last line; an interrupted run writes it too, from the parts
done, with ``"complete": false`` and ``"stopped"`` (the text :func:`stopped_text` makes, e.g. "interrupted after
part 7 of 20"). A run killed outright (SIGKILL, power) has no summary, but every part judged before is in the
journal; :func:`read_records` reads it back, also with a last line cut short by the kill.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import threading
import traceback
from pathlib import Path
from typing import Any

import numpy as np

RECORDS = "records.jsonl"


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON data: non-finite floats become None, tuples lists, numpy scalars Python ones,
    paths strings."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.generic):
        return jsonable(value.item())
    return value


def stopped_text(exc: BaseException, done: int, total: int, last: int | None = None) -> str:
    """Where and why a run stopped, for people: "interrupted after part 7 of 20" (Ctrl-C), "stopped by an error
    after part 3 of 20: ..." (``last``: the 0-based index of the last part done, default ``done - 1``; parts are
    counted from 1 as in the per-part lines)."""
    last = done - 1 if last is None else last
    where = f"after part {last + 1} of {total}" if done else f"before the first of {total} parts"
    if done and last + 1 != done:      # parts done out of order (worker pool): say how many
        where += f" ({done} done)"
    if isinstance(exc, KeyboardInterrupt):
        return f"interrupted {where}"
    return f"stopped by an error {where}: {type(exc).__name__}: {exc}"


@contextlib.contextmanager
def sigint_deferred():
    """Ctrl-C (SIGINT) waits until the block is done (in the main thread; elsewhere nothing changes): a record
    is journaled and counted as one step, never half.

    The deferral is at Python level: for the block, SIGINT's Python handler only notes the signal, and the
    handler that was there runs after the block. Blocking the signal with ``pthread_sigmask`` is not enough:
    it blocks it in the calling thread only, and in a process with other threads (a worker pool's, rclpy's)
    the kernel hands SIGINT to one of those; Python then still runs its handler in the main thread, inside
    the block (seen: a journal line written but not counted)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[tuple[int, Any]] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pending.append((signum, frame)))
    try:
        yield
    finally:
        # None: a handler not installed from Python; SIG_DFL is what it does anyway
        signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)
        if pending:
            if callable(previous):
                previous(*pending[0])
            elif previous in (signal.SIG_DFL, None):
                raise KeyboardInterrupt


class RecordLog:
    """The journal of one run (see the module docstring): ``append`` a record per part, then ``end`` or
    ``stopped``. Every line is flushed and synced, so it survives the process."""

    def __init__(self, out: Path, total: int, **meta: Any) -> None:
        self.path = Path(out) / RECORDS
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.total = int(total)
        self.done = 0
        self.last: int | None = None
        self._file = self.path.open("w", encoding="utf-8")
        self._write({"kind": "start", "total": self.total, **meta})

    def _write(self, obj: dict[str, Any]) -> None:
        if self._file.closed:
            raise ValueError(f"{self.path} is closed")
        self._file.write(json.dumps(jsonable(obj)) + "\n")
        self._file.flush()
        try:
            os.fsync(self._file.fileno())
        except OSError:       # a file system without fsync: flushed is the best there is
            pass

    def append(self, record: dict[str, Any]) -> None:
        """One part's record (a dict with its ``index``), written now (Ctrl-C waits until it is written and
        counted)."""
        with sigint_deferred():
            self._write({"kind": "part", **record})
            self.done += 1
            if "index" in record:
                self.last = int(record["index"])

    def end(self) -> None:
        self._write({"kind": "end", "done": self.done, "total": self.total})
        self._file.close()

    def stopped(self, exc: BaseException) -> str:
        """Record that the run stopped on ``exc``; returns :func:`stopped_text`."""
        text = stopped_text(exc, self.done, self.total, self.last)
        line: dict[str, Any] = {"kind": "stopped", "done": self.done, "total": self.total, "after": self.last,
                                "reason": "interrupted" if isinstance(exc, KeyboardInterrupt) else "error",
                                "text": text}
        if not isinstance(exc, KeyboardInterrupt):
            line["error"] = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        if not self._file.closed:
            self._write(line)
            self._file.close()
        return text

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()


def read_records(path: Path | str) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any] | None]:
    """(start line, part records, end or stopped line or None) of a journal; a last line cut short (the process
    was killed while writing it) is ignored."""
    path = Path(path)
    if path.is_dir():
        path = path / RECORDS
    start: dict[str, Any] = {}
    parts: list[dict[str, Any]] = []
    last: dict[str, Any] | None = None
    lines = path.read_text(encoding="utf-8").splitlines()
    for k, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            obj = json.loads(line)
        except json.JSONDecodeError:
            if k == len(lines) - 1:
                break          # cut short by a kill
            raise ValueError(f"{path}: line {k + 1} is not JSON") from None
        kind = obj.pop("kind", None)
        if kind == "start":
            start = obj
        elif kind == "part":
            parts.append(obj)
        elif kind in ("end", "stopped"):
            last = {"kind": kind, **obj}
        else:
            raise ValueError(f"{path}: line {k + 1} has no known kind ({kind!r})")
    return start, parts, last


__all__ = ["RECORDS", "RecordLog", "jsonable", "read_records", "sigint_deferred", "stopped_text"]
