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

And the service's typed contracts (ARCHITECTURE.md): no ``Any`` in the public signatures of the
service's modules, no ``getattr``/``hasattr`` probing of ports in executor, loops, supervisor
and the service package, the service's modules never import sim_bridge, and no module of
``companion`` or ``sim_bridge`` over 800 lines.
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
                 "companion/cli/fly/sim.py", "companion/service/__init__.py"):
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


# ---- the service's typed contracts (issue 10) ------------------------------------------------
#: the modules of the service: its tasks, their contracts and the laws they run
SERVICE = ("companion/contracts.py", "companion/laws.py", "companion/executor.py",
           "companion/loops.py", "companion/supervisor.py", "companion/service")
#: where a port must be used through its type, never probed
NO_PROBING = ("companion/executor.py", "companion/loops.py", "companion/supervisor.py",
              "companion/service")
MAX_LINES = 800
#: modules still over MAX_LINES while their split is under way in another branch of this wave,
#: each with who splits it. Remove an entry when its split lands; empty once they all have.
OVER_LONG_ALLOWED: dict[str, str] = {}


def _files(roots: tuple[str, ...], root: Path = ROOT) -> list[Path]:
    out: list[Path] = []
    for r in roots:
        p = root / r
        if p.is_dir():
            out += sorted(p.rglob("*.py"))
        else:   # a module that may be a package (companion/service) or a single file
            out.append(p if p.suffix == ".py" else p.with_suffix(".py"))
    return out


def _annotations(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> list[ast.expr]:
    a = fn.args
    args = [*a.posonlyargs, *a.args, *a.kwonlyargs, *([a.vararg] if a.vararg else []),
            *([a.kwarg] if a.kwarg else [])]
    return [x.annotation for x in args if x.annotation is not None] + \
        ([fn.returns] if fn.returns is not None else [])


def _mentions_any(node: ast.expr) -> bool:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        node = ast.parse(node.value, mode="eval").body   # a string annotation
    return any((isinstance(n, ast.Name) and n.id == "Any")
               or (isinstance(n, ast.Attribute) and n.attr == "Any") for n in ast.walk(node))


def any_in_public_signatures(path: Path) -> list[str]:
    """``file:line: name`` of every public function, method or class attribute of ``path``
    (not starting with ``_``, in a public class) whose annotation mentions ``Any``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    bad: list[str] = []

    def visit(body: list[ast.stmt], public: bool, where: str) -> None:
        for node in body:
            if isinstance(node, ast.ClassDef):
                visit(node.body, public and not node.name.startswith("_"), f"{node.name}.")
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                name = node.name
                if public and (not name.startswith("_") or name == "__init__") and any(
                        _mentions_any(a) for a in _annotations(node)):
                    bad.append(f"{path.name}:{node.lineno}: {where}{name}")
            elif (isinstance(node, ast.AnnAssign) and public and where
                  and isinstance(node.target, ast.Name) and not node.target.id.startswith("_")
                  and _mentions_any(node.annotation)):
                bad.append(f"{path.name}:{node.lineno}: {where}{node.target.id}")

    visit(tree.body, True, "")
    return bad


def probing_calls(path: Path) -> list[str]:
    """``file:line`` of every ``getattr`` / ``hasattr`` call in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [f"{path.name}:{n.lineno}: {n.func.id}" for n in ast.walk(tree)
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
            and n.func.id in ("getattr", "hasattr")]


def test_no_any_in_the_service_public_signatures() -> None:
    bad = [b for p in _files(SERVICE) for b in any_in_public_signatures(p)]
    assert not bad, "Any in a public signature of the service:\n" + "\n".join(bad)


def test_no_getattr_or_hasattr_probing_of_ports() -> None:
    bad = [b for p in _files(NO_PROBING) for b in probing_calls(p)]
    assert not bad, "a port probed instead of typed:\n" + "\n".join(bad)


def test_the_service_does_not_import_the_simulator() -> None:
    """The command-line layer is the composition root that wires the simulator or the Pi: the
    service's own modules never import sim_bridge (at any depth, lazily included)."""
    bad = [str(i) for p in _files(SERVICE) for i in imports_of(p) if _is(i.module, "sim_bridge")]
    assert not bad, "\n".join(bad)


def test_no_module_over_800_lines() -> None:
    long = {str(p.relative_to(ROOT)): n for pkg in ("companion", "sim_bridge")
            for p in (ROOT / pkg).rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    bad = {f: n for f, n in long.items() if f not in OVER_LONG_ALLOWED}
    assert not bad, f"modules over {MAX_LINES} lines: {bad}"


@pytest.mark.parametrize("src,n_any,n_probe", [
    ("from typing import Any\ndef f(x: Any) -> int: ...\n", 1, 0),
    ("def f(x: 'dict[str, Any]') -> None: ...\n", 1, 0),
    ("class A:\n    x: list[Any]\n    def g(self) -> typing.Any: ...\n", 2, 0),
    ("class _A:\n    def g(self, x: Any) -> None: ...\ndef _h(x: Any): ...\n", 0, 0),
    ("def f(v):\n    return getattr(v, 'yaw', None) or hasattr(v, 'x')\n", 0, 2),
    ("def f(x: int) -> float: ...\n", 0, 0),
])
def test_the_contract_checks_can_fail(tmp_path: Path, src: str, n_any: int,
                                      n_probe: int) -> None:
    p = tmp_path / "m.py"
    p.write_text(src)
    assert len(any_in_public_signatures(p)) == n_any
    assert len(probing_calls(p)) == n_probe
