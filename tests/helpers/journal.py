"""A small plan for the journal tests (and their worker subprocess)."""

from __future__ import annotations

from types import SimpleNamespace


def small_plan(n_panels: int = 3, strokes: int = 4, infeasible: str | None = None
               ) -> SimpleNamespace:
    """A plan-shaped object (the planner's Plan carries the same attributes)."""
    panels = []
    for i in range(n_panels):
        pid = f"P{i}"
        segs = [SimpleNamespace(strokes=[SimpleNamespace(hover_ned_m=(i, k * 0.1, -2.0),
                                                         duration_s=5.0 + k)
                                         for k in range(strokes)])
                for _ in range(2)]
        panels.append(SimpleNamespace(id=pid, feasible=pid != infeasible, segments=segs))
    return SimpleNamespace(panels=panels, route=[])
