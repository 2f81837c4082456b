"""A disk cache of the planner's rasterised workspace W_c (:func:`mission.planner.workspace_field`).

Building the field is ~1.5 s of CPU (IK and the masks over ~90 000 brush points, two distance
transforms per IK configuration) and every ``plan`` or ``fly`` process needs it before its
first panel; the arrays it produces depend only on

* the airframe (its JSON: every parameter, :meth:`Airframe.model_dump_json`),
* the CoG bounds (ε_l, ε_u) m,
* the code that computes them: the source of every module of the ``mission`` package (the
  grid constants live in planner.py), and the numpy and scipy versions.

The key is the SHA-256 of all of them, so an entry is found only for exactly those inputs and
the arrays loaded are the arrays the build wrote (``.npz``, no pickle; the key is stored inside
as well and checked on load). Any change to an input is a different key: the old entry is never
read again and is pruned once more than :data:`KEEP` entries exist (least recently used first).

Where: ``$PANELSWEEP_CACHE_DIR`` if set (an empty value turns the cache off), else
``$XDG_CACHE_HOME/panelsweep`` or ``~/.cache/panelsweep``; the entries are in its
``workspace-field/`` directory. The cache is an optimisation only: a directory that cannot be
written, or an entry that cannot be read, means the field is built as without it.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import time
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import scipy

__all__ = ["KEEP", "cache_dir", "field_key", "load", "store"]

KEEP = 16
"""Entries kept in the cache directory (each ~5 MB); the least recently used go first."""
_FORMAT = "panelsweep workspace field v1"
_MISSION = Path(__file__).resolve().parent


def cache_dir() -> Path | None:
    """The directory of the field entries, or None when the cache is turned off."""
    env = os.environ.get("PANELSWEEP_CACHE_DIR")
    if env is not None:
        base = Path(env) if env else None
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        base = (Path(xdg) if xdg else Path.home() / ".cache") / "panelsweep"
    return None if base is None else base / "workspace-field"


def field_key(af_json: str, bounds: tuple[float, float],
              sources: list[Path] | None = None) -> str | None:
    """SHA-256 (hex) of everything the field is computed from: the airframe's JSON, the CoG
    bounds (m, exact float reprs), the numpy and scipy versions and the bytes of ``sources``
    (default every ``mission/*.py``). None when there is no source to read (an install of
    compiled modules only): the code could change without the key, so nothing is cached."""
    files = sorted(sources if sources is not None else _MISSION.glob("*.py"))
    if not files:
        return None
    h = hashlib.sha256()
    for part in (_FORMAT, af_json, repr((float(bounds[0]), float(bounds[1]))),
                 np.__version__, scipy.__version__):
        h.update(part.encode())
        h.update(b"\0")
    for p in files:
        h.update(p.name.encode())
        h.update(b"\0")
        h.update(p.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def load(key: str, directory: Path | None = None) -> dict[str, np.ndarray] | None:
    """The arrays stored under ``key``, or None (no entry, cache off, or an unreadable or
    foreign entry)."""
    d = cache_dir() if directory is None else directory
    if d is None:
        return None
    path = d / f"{key}.npz"
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["key"]) != key:
                return None
            out = {k: z[k] for k in z.files if k != "key"}
        os.utime(path)          # recently used: the last to be pruned
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None
    return out


def store(key: str, arrays: Mapping[str, np.ndarray], directory: Path | None = None) -> bool:
    """Write ``arrays`` under ``key`` (atomically: a reader sees the whole entry or none) and
    prune the directory to :data:`KEEP` entries. False when it could not be written."""
    d = cache_dir() if directory is None else directory
    if d is None:
        return False
    tmp = None
    try:
        d.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, prefix=".tmp-", suffix=".npz",
                                         delete=False) as f:
            tmp = Path(f.name)
            np.savez(f, key=np.array(key), **arrays)
        os.replace(tmp, d / f"{key}.npz")
        tmp = None
        _prune(d)
    except OSError:
        return False
    finally:
        if tmp is not None:
            tmp.unlink(missing_ok=True)
    return True


def _prune(d: Path) -> None:
    entries = []
    now = time.time()
    for p in d.glob("*.npz"):
        try:
            mtime = p.stat().st_mtime
        except OSError:
            continue        # removed by another process meanwhile
        if p.name.startswith("."):
            # another process's entry being written, or one a killed process left behind
            if now - mtime > 3600:
                p.unlink(missing_ok=True)
            continue
        entries.append((mtime, p))
    entries.sort(reverse=True)
    for _, p in entries[KEEP:]:
        p.unlink(missing_ok=True)
