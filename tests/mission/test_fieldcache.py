"""The disk cache of the planner's W_c field (mission/fieldcache.py): a hit gives the arrays the
build wrote, any changed input misses, and a cache that cannot be used only costs the build."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from mission import fieldcache, planner
from mission.airframe import load_airframe

AF = load_airframe()
BOUNDS = (AF.cog.eps_lower_m, AF.cog.eps_upper_m)
ARRAYS = ("inside", "sdf", "psi", "why")


@pytest.fixture
def builds(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> list[tuple]:
    """A fresh cache directory, the per-process lru cache emptied, and the list of the fields
    the planner built (not loaded) from now on. The grid is 4x coarser than the planner's (16x
    fewer points, a build in ~0.1 s instead of ~1.5 s): what is cached is the same arrays."""
    monkeypatch.setenv("PANELSWEEP_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(planner, "GRID_STEP_M", 4 * planner.GRID_STEP_M)
    planner._field_cached.cache_clear()
    built: list[tuple] = []
    real = planner._build_field

    def counting(af, bounds):
        built.append(bounds)
        return real(af, bounds)

    monkeypatch.setattr(planner, "_build_field", counting)
    yield built
    planner._field_cached.cache_clear()


def _entries(tmp_path: Path) -> list[Path]:
    return sorted((tmp_path / "cache" / "workspace-field").glob("*.npz"))


def _same(a: planner.WorkspaceField, b: planner.WorkspaceField) -> None:
    for k in ARRAYS:
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert np.array_equal(x, y, equal_nan=True), k
    assert a.configs == b.configs and (a.x0, a.z0, a.h) == (b.x0, b.z0, b.h)
    assert a.af.model_dump_json() == b.af.model_dump_json()


def test_a_second_process_loads_the_arrays_the_first_built(builds, tmp_path: Path) -> None:
    first = planner.workspace_field(AF)
    assert builds == [BOUNDS] and len(_entries(tmp_path)) == 1
    planner._field_cached.cache_clear()          # as a new process: only the disk is left
    second = planner.workspace_field(AF)
    assert builds == [BOUNDS], "the second field was built, not loaded"
    assert second is not first
    _same(second, first)
    # and the loaded field plans like the built one (the rotated fields are derived from it)
    assert np.array_equal(second.rotated(0.3)[3], first.rotated(0.3)[3])


def test_other_bounds_or_another_airframe_miss(builds, tmp_path: Path) -> None:
    planner.workspace_field(AF)
    planner._field_cached.cache_clear()
    planner.workspace_field(AF, (BOUNDS[0], BOUNDS[1] + 1e-9))
    heavier = AF.model_copy(update={"brush": AF.brush.model_copy(
        update={"m_n_kg": AF.brush.m_n_kg + 0.01})})
    planner.workspace_field(heavier)
    assert builds == [BOUNDS, (BOUNDS[0], BOUNDS[1] + 1e-9), BOUNDS]
    assert len(_entries(tmp_path)) == 3


def test_a_changed_source_misses(builds, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                 ) -> None:
    """The key covers the code: a copy of the mission package with one byte of one module
    changed gives another key, and the planner builds the field again."""
    src = tmp_path / "mission"
    shutil.copytree(fieldcache._MISSION, src, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(fieldcache, "_MISSION", src)
    af_json = AF.model_dump_json()
    k0 = fieldcache.field_key(af_json, BOUNDS)
    assert k0 == fieldcache.field_key(af_json, BOUNDS)           # deterministic
    planner.workspace_field(AF)
    kin = src / "kinematics.py"
    kin.write_text(kin.read_text() + "\n# changed\n")
    k1 = fieldcache.field_key(af_json, BOUNDS)
    assert k1 != k0
    planner._field_cached.cache_clear()
    planner.workspace_field(AF)
    assert builds == [BOUNDS, BOUNDS]
    assert {p.stem for p in _entries(tmp_path)} == {k0, k1}
    monkeypatch.setattr(np, "__version__", np.__version__ + ".other")
    assert fieldcache.field_key(af_json, BOUNDS) not in (k0, k1)


def test_no_source_to_read_means_no_cache(builds, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """Compiled modules only (no mission/*.py): the key could not follow a change of the code,
    so the field is built every time and nothing is written."""
    empty = tmp_path / "compiled-only"
    empty.mkdir()
    monkeypatch.setattr(fieldcache, "_MISSION", empty)
    assert fieldcache.field_key(AF.model_dump_json(), BOUNDS) is None
    planner.workspace_field(AF)
    planner._field_cached.cache_clear()
    planner.workspace_field(AF)
    assert builds == [BOUNDS, BOUNDS] and _entries(tmp_path) == []


def test_a_corrupt_or_foreign_entry_is_built_again(builds, tmp_path: Path) -> None:
    good = planner.workspace_field(AF)
    (entry,) = _entries(tmp_path)
    entry.write_bytes(entry.read_bytes()[:1000])                  # truncated
    planner._field_cached.cache_clear()
    _same(planner.workspace_field(AF), good)
    assert len(builds) == 2
    # an entry stored under another key (renamed) is not taken for this one
    key = entry.stem
    other = "0" * 64
    assert fieldcache.store(other, {"x": np.zeros(1)}, entry.parent)
    (entry.parent / f"{other}.npz").replace(entry)
    assert fieldcache.load(key) is None
    planner._field_cached.cache_clear()
    _same(planner.workspace_field(AF), good)
    assert len(builds) == 3
    assert fieldcache.load(key) is not None                       # rewritten by the build


def test_an_unusable_cache_only_costs_the_build(builds, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("PANELSWEEP_CACHE_DIR", str(blocker))
    assert planner.workspace_field(AF).inside.any()
    assert not fieldcache.store("k", {"x": np.zeros(1)})
    monkeypatch.setenv("PANELSWEEP_CACHE_DIR", "")                # empty: turned off
    assert fieldcache.cache_dir() is None
    assert not fieldcache.store("k", {"x": np.zeros(1)}) and fieldcache.load("k") is None
    planner._field_cached.cache_clear()
    assert planner.workspace_field(AF).inside.any()
    assert builds == [BOUNDS, BOUNDS]


def test_where_the_cache_lives(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("PANELSWEEP_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert fieldcache.cache_dir() == tmp_path / "xdg" / "panelsweep" / "workspace-field"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert fieldcache.cache_dir() == tmp_path / "home" / ".cache" / "panelsweep" / \
        "workspace-field"


def test_the_directory_keeps_the_most_recently_used_entries(tmp_path: Path) -> None:
    n = fieldcache.KEEP + 3
    for i in range(n):          # more entries than kept (as other processes may leave)
        np.savez(tmp_path / f"{i:064x}.npz", key=np.array(f"{i:064x}"), x=np.full(2, i))
        os.utime(tmp_path / f"{i:064x}.npz", (1e9 + i, 1e9 + i))
    fieldcache.load(f"{0:064x}", tmp_path)      # a hit makes the oldest the newest
    stale, fresh = tmp_path / ".tmp-stale.npz", tmp_path / ".tmp-fresh.npz"
    stale.write_bytes(b"x")
    fresh.write_bytes(b"x")
    os.utime(stale, (1e9, 1e9))
    assert fieldcache.store(f"{n:064x}", {"x": np.full(2, n)}, tmp_path)
    kept = {int(p.stem, 16) for p in tmp_path.glob("[0-9a-f]*.npz")}
    assert len(kept) == fieldcache.KEEP
    assert kept == {0, *range(5, n + 1)}
    assert fresh.exists() and not stale.exists()      # a writer's file in flight is left alone
    got = fieldcache.load(f"{n:064x}", tmp_path)
    assert got is not None and np.array_equal(got["x"], np.full(2, n))
