"""Rerun the commands behind README.md's numbers and check (or rewrite) them.

    python tools/readme_numbers.py            # the short claims (plans, the CLI): seconds
    python tools/readme_numbers.py --long     # also the demo flight (minutes)
    python tools/readme_numbers.py --write    # put the measured values into README.md

Each :class:`Claim` is a pattern over README.md with one group per number (whitespace in the
pattern matches any run of spaces and line breaks, as the text is reflowed) and a function
that measures the same numbers by running the command the README names. Exit 1 when a number
differs from the measurement (beyond the claim's tolerance), 0 otherwise.
``tests/cli/test_readme_numbers.py`` runs the short claims in CI.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"

__all__ = ["CLAIMS", "Claim", "check", "main"]


@dataclass(frozen=True)
class Claim:
    """``pattern``: README text with ``{}`` where each number stands; ``measure()`` -> the
    numbers as the README writes them (strings); ``tol``: relative tolerance for numbers (0:
    exact); ``long``: needs a simulated flight."""

    name: str
    pattern: str
    measure: Callable[[], Sequence[str]]
    command: str
    tol: float = 0.0
    long: bool = False

    def regex(self) -> re.Pattern[str]:
        parts = [re.escape(p) for p in self.pattern.split("{}")]
        parts = [re.sub(r"(\\ )+", r"\\s+", p) for p in parts]
        return re.compile(r"([\w.~]+)".join(parts))


def _plan(path: str, panels: tuple[str, ...] = ()):
    from mission.loader import load_mission, select_panels
    from mission.planner import plan_mission

    return plan_mission(select_panels(load_mission(ROOT / path), panels))


def _plan_kb_per_panel() -> list[str]:
    plan = _plan("examples/row-12.yaml")
    return [f"{len(plan.to_json().encode()) / len(plan.panels) / 1000:.1f}"]


def _module() -> list[str]:
    pp = _plan("examples/row-12.yaml", ("P01",)).panels[0]
    return [str(len(pp.segments))]


def _stroke_and_module() -> list[str]:
    pp = _plan("examples/row-12.yaml", ("P01",)).panels[0]
    return [f"{pp.strokes[0].duration_s:.0f}", f"{pp.duration_s / 60:.0f}"]


def _rooftop_strokes() -> list[str]:
    plan = _plan("examples/rooftop-3.yaml")
    return [str(sum(p.n_strokes for p in plan.panels))]


_WORDS = {1: "one", 2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven",
          8: "eight", 9: "nine", 10: "ten"}


def _json_commands() -> list[str]:
    """The commands whose parser has --json, as the README lists them."""
    from companion.cli import build_parser

    def has_json(p: argparse.ArgumentParser) -> bool:
        return any("--json" in a.option_strings for a in p._actions)

    out = []
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, sp in sub.choices.items():
        inner = [a for a in sp._actions if isinstance(a, argparse._SubParsersAction)]
        if inner:
            names = [n for n, p2 in inner[0].choices.items() if has_json(p2)]
            if len(names) == len(inner[0].choices):
                out.append(name)
            out += [f"{name} {n}" for n in names if len(names) != len(inner[0].choices)]
        elif has_json(sp):
            out.append(name)
    return [", ".join(f"`{n}`" for n in out)]


def _fly(example: str, panels: tuple[str, ...] = ()) -> tuple[dict, float]:
    import tempfile

    from companion.cli.fly import FlyConfig, fly_mission

    with tempfile.TemporaryDirectory() as d:
        t0 = time.monotonic()
        s = fly_mission(FlyConfig(mission=str(ROOT / example), sim=True, quiet=True,
                                  flight_dir=str(Path(d) / "f"), panels=panels),
                        progress=False)
        return s, time.monotonic() - t0


_DEMO: list[str] = []


def _demo() -> list[str]:
    """Simulated minutes and sorties of the README's demo flight (flown once per run)."""
    if not _DEMO:
        s, _wall = _fly("examples/rooftop-3.yaml")
        _DEMO.extend([f"{s['sim_time_s'] / 60:.0f}",
                      _WORDS.get(s["sorties"], str(s["sorties"]))])
    return list(_DEMO)


CLAIMS: list[Claim] = [
    Claim("row-12 module segments", "into segments (a 1.7 m module needs {}).", _module,
          "panelsweep plan examples/row-12.yaml (P01)"),
    Claim("stroke and module time", "about {} s per stroke, so a 1.7 m module takes about {} "
          "minutes.", _stroke_and_module, "panelsweep plan examples/row-12.yaml (P01)", tol=0.1),
    Claim("rooftop-3 strokes", "segments instead of one ({} strokes,", _rooftop_strokes,
          "panelsweep plan examples/rooftop-3.yaml"),
    Claim("plan file size", "one panel a line, written as it is planned ({} KB a panel on "
          "row-12)", _plan_kb_per_panel, "panelsweep plan examples/row-12.yaml --json OUT",
          tol=0.05),
    Claim("commands with --json", "Commands that take `--json`: {}.", _json_commands,
          "panelsweep COMMAND --help"),
    Claim("the demo", "in lockstep time (~{} simulated minutes, {} sorties;", _demo,
          "panelsweep fly --sim examples/rooftop-3.yaml", tol=0.1, long=True),
    Claim("rooftop-3 flown", "(54 strokes, ~{} simulated minutes, {} sorties)", _demo,
          "panelsweep fly --sim examples/rooftop-3.yaml", tol=0.1, long=True),
]


def _same(a: str, b: str, tol: float) -> bool:
    try:
        x, y = float(a.lstrip("~")), float(b.lstrip("~"))
    except ValueError:
        return a == b
    return abs(x - y) <= tol * max(abs(y), 1e-9)


def check(text: str, claims: Sequence[Claim]) -> tuple[list[str], str]:
    """(one line per problem, the text with the measured values) for ``claims``."""
    problems = []
    for c in claims:
        rx = c.regex() if "`" not in c.pattern else re.compile(
            re.sub(r"(\\ )+", r"\\s+", re.escape(c.pattern.split("{}")[0]))
            + r"(.+?)" + re.escape(c.pattern.split("{}")[1]), re.S)
        m = rx.search(text)
        if m is None:
            problems.append(f"{c.name}: README has no text matching {c.pattern!r}")
            continue
        got = list(c.measure())
        have = [" ".join(g.split()) for g in m.groups()]
        bad = [(h, g) for h, g in zip(have, got) if not _same(h, g, c.tol)]
        if not bad:
            continue   # equal: leave the README's line breaks alone
        problems.append(f"{c.name}: README says {have}, `{c.command}` gives {got}")
        new = text[:m.start()]
        pos = m.start()
        for k, g in enumerate(got):
            new += text[pos:m.start(k + 1)] + g
            pos = m.end(k + 1)
        text = new + text[pos:]
    return problems, text


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--long", action="store_true", help="also the claims that need flights")
    ap.add_argument("--write", action="store_true", help="write the measured values")
    a = ap.parse_args(argv)
    claims = [c for c in CLAIMS if a.long or not c.long]
    problems, text = check(README.read_text(encoding="utf-8"), claims)
    for c in claims:
        print(f"checked: {c.name} ({c.command})")
    for p in problems:
        print(f"MISMATCH {p}")
    if a.write and problems:
        README.write_text(text, encoding="utf-8")
        print(f"wrote {README}")
        return 0
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
