"""A sweep's journal (one JSON line per finished point, for ``--resume``) and its progress
line."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from halfcar_opt.config.config import ConfigError
from halfcar_opt.errors import SweepError


class Journal:
    """One JSON line per finished point, flushed and synced at once.

    The first line names the tool and the sweep (:func:`config_key`); a resumed sweep
    refuses a journal of another one, and a file at the journal's path that is not a
    journal of ours is never overwritten. A line cut short by a kill is ignored. Only
    finished solves are written: an interrupted point is simply not there, and a resumed
    run solves it.
    """

    def __init__(self, path: Path, key: str, resume: bool) -> None:
        self.path, self.key = Path(path), key
        self.records: dict[str, dict] = {}
        head = self._head()
        if self.path.exists() and head is None:
            raise ConfigError("--out", f"{self.path} exists and is not a halfcar-opt sweep "
                              "journal; it is left alone")
        if resume and head is not None:
            if head.get("sweep") != key:
                raise SweepError(f"{self.path} is the journal of another sweep (its "
                                 "config or this version's sweep plan changed); remove it "
                                 "or run without --resume")
            for line in self.path.read_text(encoding="utf-8").splitlines()[1:]:
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue  # the last line of a killed run
                self.records[rec["id"]] = rec
            self._fh = open(self.path, "a", encoding="utf-8")
        else:
            if head is not None:  # an interrupted run's points: say what becomes of them
                n = max(len(self.path.read_text(encoding="utf-8").splitlines()) - 1, 0)
                print(f"halfcar-opt: warning: {self.path} holds {n} points of an "
                      "interrupted sweep; starting over without them (--resume keeps "
                      "them)", file=sys.stderr, flush=True)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, "w", encoding="utf-8")
            self._write({"tool": "halfcar-opt", "sweep": key})

    def _head(self) -> dict | None:
        try:
            with open(self.path, encoding="utf-8") as fh:
                head = json.loads(fh.readline())
        except (OSError, ValueError):
            return None
        return head if isinstance(head, dict) and "sweep" in head else None

    def _write(self, obj: dict) -> None:
        self._fh.write(json.dumps(obj) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def add(self, rec: dict) -> None:
        self.records[rec["id"]] = rec
        self._write(rec)

    def close(self) -> None:
        self._fh.close()


# ----------------------------------------------------------------------------- progress
class Progress:
    """One status line on stderr: the phase, points done, failures, time elapsed and left.

    The elapsed time runs from the start of the sweep. The time left is for the current
    phase, from the rate at which its points finish once every worker has finished one:
    a worker's first point carries its start-up (the model, the NLP, the warm-start
    solver), and anchors start cold, so neither rate is carried over.
    """

    def __init__(self, quiet: bool, workers: int = 1) -> None:
        self.quiet, self.tty, self.workers = quiet, sys.stderr.isatty(), max(1, workers)
        #: Count, but print nothing: a sweep beside the optimum keeps off the terminal
        #: line of the optimum's phases until the optimum is done.
        self.muted = False
        self.start = time.perf_counter()
        self.name, self.total, self.done, self.failed = "", 0, 0, 0
        self.times: list[float] = []

    def phase(self, name: str, total: int, done: int) -> None:
        """Start phase ``name`` of ``total`` points, ``done`` of them already journalled."""
        self.name, self.total, self.done, self.failed = name, total, done, 0
        self.times = [time.perf_counter()]
        if done and not (self.quiet or self.muted):
            print(f"pareto {name}: {done}/{total} points from the journal", file=sys.stderr)

    def left(self) -> str:
        """The phase's time left, from the completions after each worker's first."""
        n, skip = len(self.times) - 1, self.workers
        if self.done >= self.total:
            return ""
        if n <= skip:
            return ", estimating the time left"
        rate = (self.times[n] - self.times[skip]) / (n - skip)
        return f", ~{rate * (self.total - self.done):.0f} s left in this phase"

    def update(self, rec: dict) -> None:
        self.done += 1
        self.failed += not rec["success"]
        now = time.perf_counter()
        self.times.append(now)
        if self.quiet or self.muted:
            return
        bar = "#" * int(20 * self.done / max(self.total, 1))
        line = (f"pareto {self.name:7s} [{bar:<20s}] {self.done}/{self.total}, "
                f"{self.failed} failed, {now - self.start:.0f} s elapsed{self.left()}")
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n",
              file=sys.stderr, flush=True)
        if self.tty and self.done == self.total:
            print(file=sys.stderr)


