"""The live progress of a flight: a rich display on a terminal, one line per change
otherwise (a pipe, systemd's journal)."""

from __future__ import annotations

from typing import Any

__all__ = ["progress_line"]


def _progress_task(plan: Any, sim: bool = False) -> Any:
    """A coroutine factory for run_service: on a terminal a rich live display; through a pipe
    or into the journal (systemd) one line per phase change and per stroke done
    (:func:`progress_line`), so the log tells what happened when."""
    import sys

    if not sys.stdout.isatty():
        return _progress_lines(sim)

    async def run(cur: list[Any], arm: Any) -> None:
        import asyncio
        import math

        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn


        prog = Progress(TextColumn("{task.description}"), BarColumn(),
                        TextColumn("{task.completed}/{task.total}"),
                        TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
                        refresh_per_second=4)
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        with prog:
            st = cur[0].status
            panels = prog.add_task("panels", total=max(1, st.panels_total), info="")
            strokes = prog.add_task("strokes", total=max(1, st.strokes_total), info="")
            sorties = _SortieCounter()
            while True:
                ex = cur[0]
                st = ex.status
                s = arm.snap
                pitch = math.degrees(s.pitch) if s.pitch is not None else float("nan")
                n = sorties.of(ex)
                prog.update(panels, total=max(1, st.panels_total), completed=_panels_over(ex),
                            info=f"sortie {n}: {_phase_label(ex)}")
                clock = "sim" if sim else "flight"
                prog.update(strokes, total=max(1, st.strokes_total), completed=st.strokes_done,
                            info=f"stroke {st.stroke or '-'}  pitch {pitch:+.2f} deg  slider "
                                 f"{s.d_c * 100:.1f} cm  law {s.law}  "
                                 f"{clock} t={loop.time() - t0:.0f}s")
                await asyncio.sleep(0.5)

    return run


class _SortieCounter:
    """Sortie number of an executor (run_service makes one per sortie)."""

    def __init__(self) -> None:
        self._seen: list[int] = []

    def of(self, ex: Any) -> int:
        if not self._seen or self._seen[-1] != id(ex):
            self._seen.append(id(ex))
        return len(self._seen)


def _panels_over(ex: Any) -> int:
    """Panels finished (any status) in this run: the journal's across sorties and this
    executor's own (a new sortie's executor starts empty)."""
    over = set(ex.journal.panels) | {k for k, v in ex.result.panel_status.items()
                                     if v.get("status") != "pending"}
    return len(over)


def _phase_label(ex: Any) -> str:
    """'panel R2 (clean)', 'takeoff', or, once a sortie has landed after a low-battery RTL with
    strokes left, 'landed: battery swap'."""
    st = ex.status
    phase = str(st.phase)
    if phase == "done" and ex.result.ended_by == "rtl" and not ex.result.completed:
        return "landed: battery swap"
    if st.panel and phase not in ("wait_vehicle", "takeoff", "return", "done"):
        from companion.naming import shown  # a panel id from a file: printable, bounded

        return f"panel {shown(st.panel)} ({phase})"
    return phase


def progress_line(*, sortie: int, label: str, panels_over: int, panels_total: int,
                  strokes_done: int, strokes_total: int, stroke: str, t_loop: float,
                  t_wall: float, sim: bool, pitch_deg: float, slider_cm: float) -> str:
    """One non-terminal progress line; simulated and wall time labelled as such."""
    clock = f"sim {t_loop:.1f} s, wall {t_wall:.1f} s" if sim else f"flight {t_loop:.1f} s"
    return (f"[{clock}] sortie {sortie}: {label}; panels {panels_over}/{panels_total}, "
            f"strokes {strokes_done}/{strokes_total}"
            + (f" (stroke {stroke})" if stroke else "")
            + f"; pitch {pitch_deg:+.2f} deg, slider {slider_cm:.1f} cm")


def _progress_lines(sim: bool) -> Any:
    async def run(cur: list[Any], arm: Any) -> None:
        import asyncio
        import math
        import sys
        import time

        loop = asyncio.get_running_loop()
        t0, w0 = loop.time(), time.monotonic()
        sorties = _SortieCounter()
        last: tuple[Any, ...] | None = None
        while True:
            ex = cur[0]
            st = ex.status
            n = sorties.of(ex)
            label = _phase_label(ex)
            key = (n, label, st.strokes_done)
            if key != last:
                last = key
                s = arm.snap
                sys.stdout.write(progress_line(
                    sortie=n, label=label, panels_over=_panels_over(ex),
                    panels_total=st.panels_total, strokes_done=st.strokes_done,
                    strokes_total=st.strokes_total, stroke=st.stroke,
                    t_loop=loop.time() - t0, t_wall=time.monotonic() - w0, sim=sim,
                    pitch_deg=math.degrees(s.pitch) if s.pitch is not None else math.nan,
                    slider_cm=s.d_c * 100) + "\n")
                sys.stdout.flush()
            await asyncio.sleep(0.2)

    return run
