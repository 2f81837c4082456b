"""The dependency rule of DESIGN.md, checked on the source with :mod:`ast`.

Every ``.py`` file of the four packages is parsed and every import is collected, wherever it is
(module level, inside functions and methods, under ``if TYPE_CHECKING``, relative imports resolved
against the file's package, ``importlib.import_module("...")`` / ``__import__("...")`` with a
literal name), then checked against the rule:

- ``mission`` imports nothing of ``hardware``, ``companion`` or ``sim_bridge`` (and, being the pure
  layer, no asyncio, sockets, GPIO or MAVLink libraries);
- ``hardware`` imports only ``mission`` and its own package;
- ``sim_bridge`` imports only ``mission`` and ``hardware.interfaces`` (not ``hardware.pi``,
  ``hardware.config``, ``hardware.factory``, not ``companion``);
- ``companion`` imports ``sim_bridge`` only in the CLI modules that wire ``--sim``
  (``companion/cli/*.py``).
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mission", "hardware", "companion", "sim_bridge")
# mission is numpy/scipy only: no event loop, no sockets, no pins, no MAVLink (DESIGN.md layout)
IMPURE = ("asyncio", "socket", "selectors", "gpiozero", "pigpio", "lgpio", "board", "busio",
          "adafruit_pca9685", "adafruit_bno055", "Adafruit_PureIO", "pymavlink", "mavsdk",
          "serial")


@dataclass(frozen=True)
class Import:
    """One imported module name found in ``file`` at ``line``."""

    file: str
    line: int
    module: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: imports {self.module}"


def _package_of(rel: Path) -> list[str]:
    """Dotted package parts of the module at ``rel`` (for resolving relative imports)."""
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        return parts[:-1]
    return parts[:-1]


def imports_of(path: Path, root: Path = ROOT) -> list[Import]:
    """Every module name ``path`` imports, at any nesting depth, relative names resolved."""
    rel = path.relative_to(root)
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(rel))
    pkg = _package_of(rel)
    out: list[Import] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [Import(str(rel), node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # ``from hardware import interfaces`` imports the submodule hardware.interfaces
            out += [Import(str(rel), node.lineno, f"{mod}.{a.name}" if mod else a.name)
                    for a in node.names]
            if mod:
                out.append(Import(str(rel), node.lineno, mod))
        elif isinstance(node, ast.Call):
            f = node.func
            name = (f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name)
                    else "")
            if (name in ("import_module", "__import__") and node.args
                    and isinstance(node.args[0], ast.Constant)
                    and isinstance(node.args[0].value, str)):
                out.append(Import(str(rel), node.lineno, node.args[0].value))
    return out


def _is(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def violation(imp: Import) -> str | None:
    """Why ``imp`` breaks the dependency rule, or None when it is allowed."""
    top = Path(imp.file).parts[0]
    m = imp.module
    own = [p for p in PACKAGES if _is(m, p)]
    if top == "mission":
        if own and own[0] != "mission":
            return "mission imports nothing of hardware/companion/sim_bridge"
        if any(_is(m, lib) for lib in IMPURE):
            return "mission is the pure layer (no asyncio, sockets, GPIO or MAVLink)"
    elif top == "hardware":
        if own and own[0] not in ("mission", "hardware"):
            return "hardware imports only mission and its own package"
    elif top == "sim_bridge":
        if _is(m, "companion"):
            return "sim_bridge never imports companion"
        if _is(m, "hardware") and not _is(m, "hardware.interfaces") and m != "hardware":
            return "sim_bridge imports only hardware.interfaces of hardware"
    elif top == "companion":
        in_cli = Path(imp.file).parts[:2] == ("companion", "cli")
        if _is(m, "sim_bridge") and not in_cli:
            return "companion imports sim_bridge only in the CLI modules (companion/cli/*.py)"
    return None


def _sources() -> list[Path]:
    return sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


def test_every_package_file_is_scanned() -> None:
    files = {str(p.relative_to(ROOT)) for p in _sources()}
    for must in ("mission/kinematics.py", "hardware/pi/servos.py", "sim_bridge/sim_hw.py",
                 "companion/cli/fly.py", "companion/service.py"):
        assert must in files


@pytest.mark.parametrize("pkg", PACKAGES)
def test_dependency_rule(pkg: str) -> None:
    bad: dict[tuple[str, int], str] = {}  # one line per import statement
    for p in _sources():
        if p.relative_to(ROOT).parts[0] == pkg:
            for imp in imports_of(p):
                if (why := violation(imp)) and (imp.file, imp.line) not in bad:
                    bad[imp.file, imp.line] = f"{imp}  ({why})"
    assert not bad, "dependency rule of DESIGN.md broken:\n" + "\n".join(bad.values())


# The checker itself must be able to fail: each case is a snippet in a file of a package.
@pytest.mark.parametrize("file,src,bad", [
    ("mission/x.py", "def f():\n    from sim_bridge.world import World\n", True),
    ("mission/x.py", "import asyncio\n", True),
    ("mission/x.py", "from . import cog\nfrom .kinematics import servo_to_link\n", False),
    ("mission/x.py", "import importlib\nimportlib.import_module('companion.link')\n", True),
    ("hardware/x.py", "class A:\n    def f(self):\n        import sim_bridge.sim_hw\n", True),
    ("hardware/pi/x.py", "from ..interfaces import Slider\nfrom mission.airframe import A\n",
     False),
    ("hardware/pi/x.py", "from ..factory import open_hardware\n", False),
    ("hardware/pi/x.py", "from ... import companion\n", True),  # resolved past the package
    ("sim_bridge/x.py", "from .world import World\n", False),
    ("sim_bridge/x.py", "from hardware.interfaces import Slider\n", False),
    ("sim_bridge/x.py", "from hardware import interfaces\n", False),
    ("sim_bridge/x.py", "from hardware.config import SliderConfig\n", True),
    ("sim_bridge/x.py", "from hardware import pi\n", True),
    ("sim_bridge/x.py", "from companion.control import SliderPID\n", True),
    ("companion/x.py", "def f():\n    from sim_bridge.clock import run_lockstep\n", True),
    ("companion/cli/x.py", "def f():\n    from sim_bridge.clock import run_lockstep\n", False),
    ("companion/x.py", "from hardware.interfaces import HardwareSet\n", False),
])
def test_checker_finds_violations(tmp_path: Path, file: str, src: str, bad: bool) -> None:
    p = tmp_path / file
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(src)
    found = imports_of(p, tmp_path)
    assert any(violation(imp) for imp in found) == bad, (file, src, [str(f) for f in found])
