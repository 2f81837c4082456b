"""Which flight a ``panelsweep fly`` run continues, and where its files go (issue 13).

Re-running the same command on the same mission resumes it. The journal of a flight lives in
the state directory (``$XDG_STATE_HOME/panelsweep``, default ``~/.local/state/panelsweep``;
the systemd unit's ``/var/lib/panelsweep/panelsweep``) under a name made of the mission's
identity and its plan's digest::

    flights/<file_stem(mission name)>.<plan digest>[.sim].journal.json

and it names the flight directory its runs log into. A run without ``--flight-dir`` and
``--journal`` therefore

* resumes the flight of that journal when it is not finished (logs appended in its flight
  directory: the summary covers every run);
* starts a new flight (a new ``flights/<stem>-<time>`` directory) when there is none, when the
  last one is finished (complete and its summary written: the next day's cleaning), or with
  ``--fresh``;
* starts a new flight when the plan changed (another digest: the mission file, the
  airframe, the planner or ``--panels`` differ) and says so in one line. The old journal's
  strokes belong to another plan's strokes: applying them could leave a stroke of the new plan
  unbrushed, while starting over only brushes some glass twice. This is what ArduPilot does
  with a mission uploaded anew (it starts at its first item). The old journal is kept: the
  old plan still resumes from it.

Simulated and real flights of one mission never share a journal (``.sim``): a rehearsal must
not mark the real mission's strokes as done.

With an explicit ``--journal`` (and/or ``--flight-dir``: its ``journal.json``) the user named
the journal: it is resumed when unfinished, and one written for another plan is refused
(exit 2, :class:`companion.journal.JournalError`: ``--fresh`` or another path) rather than
overwritten. A finished one starts a new flight there.
"""

from __future__ import annotations

import csv
import io
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from companion.journal import Journal, JournalError, iter_plan_strokes, plan_digest
from companion.naming import file_stem, shown
from mission.plan_io import Plan

__all__ = [
    "ContactRecord",
    "ContactStream",
    "FlightPlace",
    "locate_flight",
    "open_flight",
    "state_journal",
]


@dataclass(frozen=True, slots=True)
class FlightPlace:
    """Where one run logs and journals. ``resume``: open the journal as it is (an unfinished
    flight); otherwise a fresh one. ``note``: one line for the operator ("" when there is
    nothing to say)."""

    flight_dir: Path
    journal: Path
    resume: bool
    note: str = ""


def state_journal(state_dir: Path, mission_name: str, digest: str, sim: bool) -> Path:
    """The state directory's journal of (mission, plan digest, simulated or not)."""
    return state_dir / "flights" / (f"{file_stem(mission_name)}.{digest}"
                                    f"{'.sim' if sim else ''}.journal.json")


def _peek(path: Path) -> dict[str, Any] | None:
    """The journal's JSON, None when it cannot be read (Journal.open then says why)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _new_dir(root: Path, mission_name: str, stamp: str) -> Path:
    """``root/<stem>-<stamp>``, with ``-2``, ``-3`` ... when a flight of the same second has it."""
    base = root / f"{file_stem(mission_name)}-{stamp}"
    d, n = base, 1
    while d.exists():
        n += 1
        d = base.with_name(f"{base.name}-{n}")
    return d


def _progress(data: dict[str, Any], total: int) -> str:
    done = len(data.get("done") or [])
    return f"{done} of {total} strokes done"


def locate_flight(*, mission_name: str, plan: Plan, sim: bool, state_dir: Path,
                  flight_dir: str | None = None, journal: str | None = None,
                  fresh: bool = False, flights_root: Path = Path("flights"),
                  stamp: str | None = None) -> FlightPlace:
    """Decide which flight this run continues (module docstring); nothing is written."""
    digest = plan_digest(plan)
    total = sum(1 for _ in iter_plan_strokes(plan))
    label = shown(mission_name, 60)
    stamp = stamp or time.strftime("%Y%m%d-%H%M%S")  # a name for people, not the loop's clock
    if flight_dir is not None or journal is not None:
        jpath = Path(journal) if journal is not None else Path(flight_dir or ".") / "journal.json"
        data = None if fresh else _peek(jpath)
        if data is not None and data.get("finished"):
            fd = Path(flight_dir) if flight_dir else _new_dir(flights_root, mission_name, stamp)
            return FlightPlace(fd, jpath, False, f"mission {label}: the flight of {jpath} is "
                               "finished: starting a new one")
        if flight_dir is not None:
            fd = Path(flight_dir)
        elif data is not None and data.get("flight_dir") and Path(data["flight_dir"]).is_dir():
            fd = Path(data["flight_dir"])
        else:
            fd = _new_dir(flights_root, mission_name, stamp)
        resume = jpath.exists() and not fresh
        note = (f"mission {label}: resuming in {shown(str(fd), 200)} "
                f"({_progress(data, total)}; --fresh starts over)"
                if resume and data is not None and data.get("plan_digest") == digest else "")
        return FlightPlace(fd, jpath, resume, note)

    jpath = state_journal(state_dir, mission_name, digest, sim)
    data = None if fresh else _peek(jpath)
    if fresh or not jpath.exists():
        note = "" if fresh else _changed_plan_note(state_dir, mission_name, digest, sim, label)
        return FlightPlace(_new_dir(flights_root, mission_name, stamp), jpath, False, note)
    if data is not None and data.get("finished"):
        return FlightPlace(_new_dir(flights_root, mission_name, stamp), jpath, False,
                           f"mission {label}: its last flight "
                           f"({shown(str(data.get('flight_dir', '')), 200)}) is finished: "
                           "starting a new one")
    recorded = Path(str(data.get("flight_dir") or "")) if data is not None else None
    if recorded is not None and str(recorded) and recorded.is_dir():
        return FlightPlace(recorded, jpath, True,
                           f"mission {label}: resuming the unfinished flight in "
                           f"{shown(str(recorded), 200)} ({_progress(data or {}, total)}; "
                           "--fresh starts over)")
    # the journal without its flight directory (removed): the progress still holds, so
    # nothing is brushed twice; the logs of the earlier runs are gone
    fd = _new_dir(flights_root, mission_name, stamp)
    return FlightPlace(fd, jpath, True,
                       f"mission {label}: resuming from {shown(str(jpath), 200)} "
                       f"({_progress(data or {}, total)}); its flight directory is gone: "
                       f"this run logs into {shown(str(fd), 200)}")


def _changed_plan_note(state_dir: Path, mission_name: str, digest: str, sim: bool,
                       label: str) -> str:
    """One line when an unfinished flight of this mission exists for another plan."""
    suffix = ".sim.journal.json" if sim else ".journal.json"
    stem = file_stem(mission_name)
    for p in sorted((state_dir / "flights").glob(f"{stem}.*{suffix}")):
        other = p.name[len(stem) + 1:-len(suffix)]
        if other == digest or "." in other:    # ours, or a .sim journal seen from a real run
            continue
        data = _peek(p)
        if data is None or data.get("finished"):
            continue
        return (f"mission {label}: the plan changed since the unfinished flight in "
                f"{shown(str(data.get('flight_dir', '')), 200)} (plan {other}, now {digest}): "
                f"not resuming it, starting a new flight (its journal stays: "
                f"{shown(str(p), 200)})")
    return ""


def open_flight(*, mission_name: str, plan: Plan, sim: bool, state_dir: Path,
                flight_dir: str | None = None, journal: str | None = None,
                fresh: bool = False, flights_root: Path = Path("flights"),
                say: Callable[[str], None] | None = None) -> tuple[Path, Journal]:
    """:func:`locate_flight`, then the flight directory made and the journal opened (this run
    counted, the flight directory recorded in it); the note goes to ``say`` (default: one line
    on stderr). Raises JournalError (exit 2) for an explicit journal of another plan or a
    corrupt one."""
    place = locate_flight(mission_name=mission_name, plan=plan, sim=sim, state_dir=state_dir,
                          flight_dir=flight_dir, journal=journal, fresh=fresh,
                          flights_root=flights_root)
    if place.note:
        (say or _stderr)(place.note)
    place.flight_dir.mkdir(parents=True, exist_ok=True)
    try:
        j = Journal.open(place.journal, plan, mission_name, fresh=not place.resume,
                         flight_dir=place.flight_dir.resolve())
    except JournalError:
        _remove_if_empty(place.flight_dir)
        raise
    return place.flight_dir, j


def _remove_if_empty(d: Path) -> None:
    try:
        d.rmdir()
    except OSError:
        pass


def _stderr(line: str) -> None:
    sys.stderr.write(f"panelsweep: {line}\n")
    sys.stderr.flush()


class ContactRecord(Protocol):
    """The simulated plant's brush contact record (sim_bridge.arm_plant.ArmPlant's outputs)."""

    def contact_panels(self) -> list[str]: ...

    def contact_path(self, panel_id: str) -> dict[str, Any]: ...


class ContactStream:
    """contact.csv written as the brush goes: :meth:`flush` appends the samples recorded since
    the last flush (force 0 where the brush was not spinning: only brushing cleans), with the
    run's time offset. The journal flushes it before every write, so a stroke on disk as done
    has its contact on disk too, whenever the process is killed. ``append``: a resumed
    flight's run adds to the earlier runs' record; else it starts empty."""

    def __init__(self, record: ContactRecord, path: Path, *, append: bool,
                 t_offset: float = 0.0):
        from companion.summary import CONTACT_COLUMNS

        self.record, self.path, self.t_offset = record, Path(path), float(t_offset)
        self._written: dict[str, int] = {}
        self.closed = False
        if append and self.path.exists() and self.path.stat().st_size > 0:
            with open(self.path, "rb") as f:
                f.seek(-1, 2)
                torn = f.read(1) != b"\n"
            with open(self.path, "a", encoding="utf-8") as f:
                if torn:
                    f.write("\n")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.path.write_text(",".join(CONTACT_COLUMNS) + "\n", encoding="utf-8")

    def flush(self, _path: Path | None = None) -> None:
        if self.closed:
            return
        buf = io.StringIO()
        w = csv.writer(buf)    # panel ids are labels from a file: quoted as CSV needs
        for pid in self.record.contact_panels():
            cp = self.record.contact_path(pid)
            start = self._written.get(pid, 0)
            n = len(cp["t"])
            if n <= start:
                continue
            force = cp["force"][start:] * (cp["duty"][start:] > 0)
            for t, x, u, fn in zip(cp["t"][start:], cp["x_s"][start:], cp["y_s"][start:],
                                   force):
                w.writerow([f"{t + self.t_offset:.3f}", pid, f"{x:.4f}", f"{u:.4f}",
                            f"{fn:.3f}"])
            self._written[pid] = n
        if buf.tell():
            with open(self.path, "a", newline="", encoding="utf-8") as f:
                f.write(buf.getvalue())
