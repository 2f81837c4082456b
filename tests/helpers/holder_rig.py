"""The simulator's arm plant on its own clock with a panel under the brush: the rig of the
press-control tests (tests/companion/test_press.py, test_align.py). Not a test module."""

from __future__ import annotations

import math

from sim_bridge.sim_hw import standalone_sim_hardware
from sim_bridge.world import Panel

LEVEL = (1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0)


class Clock:
    """A settable clock (s)."""

    t = 0.0

    def __call__(self) -> float:
        return self.t


def holder_rig(panel_up_m: float = 0.0):
    """(hw, standalone arm, clock): the arm's base level 1 m up, a level 2 × 2 m panel with its
    surface ``panel_up_m`` above the brush point (0: exactly where a plan puts it)."""
    clock = Clock()
    hw = standalone_sim_hardware(clock=clock)
    sa = hw.holder.standalone
    sa.arm.base_pose = ((0.0, 0.0, -1.0), LEVEL)
    sa.sync()
    clock.t = 0.5
    sa.sync()
    b = sa.arm.brush_ned
    sa.arm.add_panel(Panel("P", (b[0] - 1.0, b[1] - 1.0, b[2] - panel_up_m), math.pi, 0.0,
                           2.0, 2.0))
    return hw, sa, clock
