"""The simulated autopilot's flavours are strategy objects: the shared core never branches on
which firmware it is, and each flavour answers every question the core asks."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from sim_bridge.autopilot import FLAVOURS, Flavour, SimAutopilot
from sim_bridge.world import World

PKG = Path(__file__).resolve().parents[2] / "sim_bridge" / "autopilot"
SHARED = ("core.py", "modes.py", "commands.py", "setpoints.py", "microservices.py",
          "telemetry.py", "protocol.py")


def _asks_flavour(node: ast.AST) -> bool:
    """``node`` reads which firmware this is: ``self.px4``, ``self.flavor``, ``fw.name`` or a
    flavour's name as a literal."""
    for n in ast.walk(node):
        if isinstance(n, ast.Attribute) and (n.attr in ("px4", "flavor") or (
                n.attr == "name" and isinstance(n.value, ast.Attribute) and n.value.attr == "fw")):
            return True
        if isinstance(n, ast.Constant) and n.value in ("px4", "arducopter"):
            return True
    return False


@pytest.mark.parametrize("name", SHARED)
def test_shared_modules_never_branch_on_the_flavour(name):
    tree = ast.parse((PKG / name).read_text(encoding="utf-8"))
    branches = [f"{name}:{n.lineno}" for n in ast.walk(tree)
                if isinstance(n, ast.If | ast.IfExp | ast.While) and _asks_flavour(n.test)]
    assert branches == []


def test_the_branch_check_sees_a_flag():
    assert _asks_flavour(ast.parse("self.px4 and x", mode="eval").body)
    assert _asks_flavour(ast.parse("self.flavor == 'px4'", mode="eval").body)
    assert _asks_flavour(ast.parse("self.fw.name != 'arducopter'", mode="eval").body)
    assert not _asks_flavour(ast.parse("self.fw.answers_ping", mode="eval").body)


@pytest.mark.parametrize("flavor", sorted(FLAVOURS))
def test_every_flavour_implements_the_whole_strategy(flavor):
    cls = FLAVOURS[flavor]
    assert issubclass(cls, Flavour) and not getattr(cls, "__abstractmethods__", None)
    ap = SimAutopilot(World(), flavor)
    assert ap.fw.name == flavor and isinstance(ap.fw, cls)
    assert ap.mode == cls.boot_mode and ap.modes is cls.modes
    assert ap.custom_mode() == cls(ap).custom_mode(ap.mode)


def test_unknown_flavour_is_refused():
    with pytest.raises(ValueError, match="flavor must be"):
        SimAutopilot(World(), "inav")
