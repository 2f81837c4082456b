"""Mission progress journal: which strokes are done, which panels finished or were skipped.

The executor writes the journal after every stroke. A write is atomic (temp file in the same
directory, ``fsync``, ``os.replace``, ``fsync`` of the directory), so a service that is killed at
any instant leaves either the old or the new journal on disk, never a torn one. A restarted
service loads it and resumes with the first stroke not yet done: nothing is done twice, nothing is
skipped.

A journal belongs to one plan: it stores a digest of the plan's stroke structure, and a journal
written for another plan is refused (:class:`JournalError`) rather than silently applied. It
also names the flight directory its runs log into (``flight_dir``) and says when the flight is
over (``finished``: complete and its summary written); :mod:`companion.flightdir` finds the
journal of an unfinished flight by mission and plan digest.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mission.errors import PanelsweepError
from mission.plan_io import PanelPlan, Plan, Segment, Stroke

__all__ = [
    "Journal",
    "JournalError",
    "StrokeKey",
    "atomic_write_text",
    "iter_plan_strokes",
    "plan_digest",
    "route_panels",
]

_VERSION = 1


class JournalError(PanelsweepError):
    """A journal file that cannot be used (corrupt, or written for another plan)."""


@dataclass(frozen=True, slots=True, order=True)
class StrokeKey:
    """Identity of one stroke in a plan: panel id, segment index, stroke index (0-based)."""

    panel_id: str
    segment: int
    stroke: int

    def as_list(self) -> list[Any]:
        return [self.panel_id, self.segment, self.stroke]

    @classmethod
    def from_list(cls, v: Iterable[Any]) -> StrokeKey:
        p, s, k = list(v)
        return cls(str(p), int(s), int(k))

    def __str__(self) -> str:
        return f"{self.panel_id}/{self.segment}/{self.stroke}"


def iter_plan_strokes(plan: Plan) -> Iterator[tuple[StrokeKey, PanelPlan, Segment, Stroke]]:
    """Every stroke of the feasible panels of ``plan`` in execution order.

    Yields ``(key, panel_plan, segment, stroke)``; infeasible panels yield nothing.
    """
    for pp in route_panels(plan):
        if not pp.feasible:
            continue
        for si, seg in enumerate(pp.segments):
            for ki, st in enumerate(seg.strokes):
                yield StrokeKey(str(pp.id), si, ki), pp, seg, st


def route_panels(plan: Plan) -> list[PanelPlan]:
    """The plan's panels in flying order: the route (feasible panels) first, then the panels
    the route leaves out (infeasible ones, reported but not flown)."""
    route = list(plan.route)
    if not route:
        return list(plan.panels)
    by_id = {str(p.id): p for p in plan.panels}
    first = [by_id[str(i)] for i in route if str(i) in by_id]
    seen = {str(p.id) for p in first}
    return first + [p for p in plan.panels if str(p.id) not in seen]


def plan_digest(plan: Plan) -> str:
    """A short digest of the plan's structure: panel ids, feasibility, stroke counts, durations
    (ms) and hover points (mm). Two plans with the same digest execute the same strokes."""
    h = hashlib.sha256()
    for pp in plan.panels:
        h.update(f"P{pp.id}:{int(bool(pp.feasible))};".encode())
        if not pp.feasible:
            continue
        for seg in pp.segments:
            h.update(b"S")
            for st in seg.strokes:
                hov = ",".join(f"{round(float(v) * 1000)}" for v in st.hover_ned_m)
                h.update(f"k{round(float(st.duration_s) * 1000)}@{hov};".encode())
    return h.hexdigest()[:16]


def _umask() -> int:
    mask = os.umask(0o022)   # reading the umask means setting it: put it straight back
    os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically and durably (temp + fsync + os.replace + dir fsync).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # one policy for every file of a flight and of the state dir: created with the
        # process umask (0644 under the default 022), like the tlog and CSVs; mkstemp alone
        # would make this one 0600
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:  # make the rename itself durable
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:  # some filesystems refuse fsync on a directory; the data is already safe
        pass


class Journal:
    """Progress of one mission on disk.

    ``done`` lists finished strokes in the order they finished; ``panels`` maps a panel id to
    ``{"status": "cleaned"|"skipped"|"aborted", "reason": str}`` once the panel is over.
    ``runs`` counts how many times a service started on this journal (and each sortie after
    the first). ``flight_dir`` is where its runs log; ``finished`` is set once the flight is
    complete and its summary is written: a finished flight is never resumed. The callables in
    ``before_save`` run before every write (the simulator's contact record is flushed there, so
    a stroke on disk as done always has its brush contact on disk too).
    """

    def __init__(self, path: str | Path, digest: str, mission_name: str = ""):
        self.path = Path(path)
        self.digest = digest
        self.mission_name = mission_name
        self.done: list[StrokeKey] = []
        self._done_set: set[StrokeKey] = set()
        self.panels: dict[str, dict[str, str]] = {}
        self.runs = 0
        self.complete = False
        self.finished = False
        self.flight_dir = ""
        self.before_save: list[Callable[[], None]] = []

    # ---- construction ------------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | Path, plan: Plan, mission_name: str = "",
             fresh: bool = False, flight_dir: str | Path | None = None) -> Journal:
        """Open (or create) the journal at ``path`` for ``plan`` and count this run;
        ``flight_dir`` (when given) is recorded as where the flight logs.

        Raises :class:`JournalError` if the file exists, ``fresh`` is false and it is corrupt or
        was written for a different plan.
        """
        j = cls(path, plan_digest(plan), mission_name)
        if j.path.exists() and not fresh:
            j._load()
        if flight_dir is not None:
            j.flight_dir = str(flight_dir)
        j.runs += 1
        j.save()
        return j

    def _load(self) -> None:
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            version = data["version"]
            digest = data["plan_digest"]
            done = [StrokeKey.from_list(v) for v in data["done"]]
            panels = {str(k): dict(v) for k, v in data["panels"].items()}
            runs = int(data.get("runs", 0))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise JournalError(f"{self.path}: journal cannot be read ({exc}); "
                               "remove it or start with --fresh") from None
        if version != _VERSION:
            raise JournalError(f"{self.path}: version = {version!r}: expected {_VERSION}")
        if digest != self.digest:
            raise JournalError(
                f"{self.path}: plan_digest = {digest!r}: the journal belongs to another plan "
                f"(this plan is {self.digest!r}); use another --journal or --fresh")
        self.done = done
        self._done_set = set(done)
        self.panels = panels
        self.runs = runs
        self.complete = bool(data.get("complete", False))
        self.finished = bool(data.get("finished", False))
        self.flight_dir = str(data.get("flight_dir", ""))

    # ---- queries -----------------------------------------------------------------------------
    def is_done(self, key: StrokeKey) -> bool:
        return key in self._done_set

    def panel_over(self, panel_id: str) -> bool:
        """True when the panel was finished (cleaned, skipped or aborted) in an earlier run."""
        return str(panel_id) in self.panels

    def remaining(self, plan: Plan) -> list[StrokeKey]:
        """Strokes of ``plan`` not done yet, of panels not over, in execution order."""
        return [k for k, pp, _s, _t in iter_plan_strokes(plan)
                if not self.is_done(k) and not self.panel_over(pp.id)]

    # ---- updates (each one durable before it returns) ----------------------------------------
    def mark_stroke_done(self, key: StrokeKey) -> None:
        if key in self._done_set:
            raise JournalError(f"{self.path}: stroke {key} is already journalled as done")
        self.done.append(key)
        self._done_set.add(key)
        self.save()

    def mark_panel(self, panel_id: str, status: str, reason: str = "") -> None:
        self.panels[str(panel_id)] = {"status": status, "reason": reason}
        self.save()

    def mark_complete(self) -> None:
        self.complete = True
        self.save()

    def mark_finished(self) -> None:
        """The flight is over: complete and its summary written (a new start flies anew)."""
        self.finished = True
        self.save()

    def to_dict(self) -> dict[str, Any]:
        return {
            "version": _VERSION,
            "mission": self.mission_name,
            "plan_digest": self.digest,
            "runs": self.runs,
            "done": [k.as_list() for k in self.done],
            "panels": self.panels,
            "complete": self.complete,
            "finished": self.finished,
            "flight_dir": self.flight_dir,
        }

    def save(self) -> None:
        for flush in self.before_save:
            flush()
        atomic_write_text(self.path, json.dumps(self.to_dict(), indent=1) + "\n")
