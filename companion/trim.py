"""What a slider law learnt about the machine, kept per airframe between sorties and runs.

The feedback law (``companion.laws.FeedbackSliderLaw``) learns the counterweight trim that the
nominal airframe model misses (a brush heavier than its file, a pack off its weight). It is the
machine's, not the flight's: written next to the journal (the state dir on the drone,
``~/.local/state/panelsweep/``; the flight dir with ``--sim``) as ``trim-<airframe>.json`` after
every sortie and at the end, and read when the next run's law is built, so the next sortie flies
with it from its first period. A file written for another airframe model (same name, other
numbers: its digest differs), another law or that cannot be read is not used (the event log
says why).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

from companion.journal import atomic_write_text
from companion.naming import file_stem

if TYPE_CHECKING:
    from mission.airframe import Airframe

__all__ = ["airframe_digest", "load_learnt", "save_learnt", "trim_path"]


def trim_path(state_dir: Path, af: Airframe) -> Path:
    """Where ``af``'s learnt trim lives in ``state_dir``."""
    return Path(state_dir) / f"trim-{file_stem(af.name)}.json"


def airframe_digest(af: Airframe) -> str:
    """A digest of the airframe's numbers (a learnt trim is only valid for the same model)."""
    text = json.dumps(af.model_dump(mode="json"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_learnt(path: Path, af: Airframe, law: str) -> tuple[dict[str, float], str]:
    """(what ``law`` learnt on ``af`` before, why-not) from ``path``: ({}, reason) when there
    is none that applies."""
    p = Path(path)
    if not p.exists():
        return {}, "none yet"
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
        learnt = {str(k): float(v) for k, v in dict(d["learnt"]).items()}
        if d.get("airframe_digest") != airframe_digest(af):
            return {}, f"{p.name} is for another version of airframe {af.name!r}"
        if d.get("law") != law:
            return {}, f"{p.name} was learnt by law {d.get('law')!r}"
    except (OSError, ValueError, TypeError, KeyError) as exc:
        return {}, f"{p.name} unreadable ({exc.__class__.__name__})"
    if not all(math.isfinite(v) for v in learnt.values()):
        return {}, f"{p.name} holds a non-finite value"
    return learnt, ""


def save_learnt(path: Path, af: Airframe, law: str, learnt: dict[str, float]) -> bool:
    """Write ``learnt`` (nothing when empty); True if written."""
    if not learnt:
        return False
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(path), json.dumps({
        "airframe": af.name, "airframe_digest": airframe_digest(af), "law": law,
        "learnt": {k: float(v) for k, v in learnt.items()}}, indent=1) + "\n")
    return True
