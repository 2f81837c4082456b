"""Wall and CPU time of the test suite as CI runs it (``python -m pytest -q -n auto``, the
README's second command), with the slowest tests.

The suite runs in a child process of this script's Python from this checkout; CPU is the
children's user + system time (pytest, its xdist workers and every process they start), so
CPU / wall says how well the run used the cores. ``--quick``: only the tests not marked
``slow`` (no flight of a whole mission). Extra arguments after ``--`` go to pytest (e.g. a
directory). ``--durations-json OUT`` writes every test's duration (from pytest's JUnit XML)
in the form tests/conftest.py reads from tests/data/durations.json to start the longest first.
Each test's CPU seconds (its worker's and the processes it started and waited for, setup to
teardown: tests/conftest.py records them when PANELSWEEP_SUITE_CPU=1) are printed beside its
wall time, with the CPU per file; ``--cpu-json OUT`` writes them.

    nice -n 10 python bench/suite.py [--quick] [--top 25] [--durations-json OUT]
                                     [--cpu-json OUT] [-- ARGS]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]

__all__ = ["junit_cpu", "junit_durations", "main"]


def junit_durations(xml: Path) -> dict[str, float]:
    """Seconds per test node id (``tests/x/test_y.py::test_z[param]``) from a JUnit XML, setup
    and teardown included (a module fixture's flight counts to the first test that needs it)."""
    out: dict[str, float] = {}
    for nodeid, tc in _testcases(xml):
        out[nodeid] = out.get(nodeid, 0.0) + float(tc.get("time", 0.0))
    return out


def junit_cpu(xml: Path) -> dict[str, float]:
    """CPU seconds per test node id from the ``cpu_s`` property tests/conftest.py records (tests
    without it, e.g. skipped at collection, are left out)."""
    out: dict[str, float] = {}
    for nodeid, tc in _testcases(xml):
        for prop in tc.iter("property"):
            if prop.get("name") == "cpu_s":
                out[nodeid] = out.get(nodeid, 0.0) + float(prop.get("value", 0.0))
    return out


def _testcases(xml: Path) -> list[tuple[str, ET.Element]]:
    out: list[tuple[str, ET.Element]] = []
    for tc in ET.parse(xml).getroot().iter("testcase"):
        cls, name = tc.get("classname", ""), tc.get("name", "")
        parts = cls.split(".")
        # classname is the module path dotted, then any class: find where the file ends
        for i in range(len(parts), 0, -1):
            path = Path(*parts[:i]).with_suffix(".py")
            if (ROOT / path).exists():
                nodeid = "::".join([path.as_posix(), *parts[i:], name])
                break
        else:
            nodeid = f"{cls}::{name}"
        out.append((nodeid, tc))
    return out


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, extra = argv[:i], argv[i + 1:]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="only the tests not marked slow")
    ap.add_argument("--top", type=int, default=25, help="print this many slowest tests")
    ap.add_argument("--workers", default="auto", help="pytest-xdist -n (default auto)")
    ap.add_argument("--durations-json", type=Path, default=None, metavar="OUT")
    ap.add_argument("--cpu-json", type=Path, default=None, metavar="OUT")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-suite-") as d:
        xml = Path(d) / "junit.xml"
        cmd = [sys.executable, "-m", "pytest", "-q", "-n", a.workers, "-p", "no:cacheprovider",
               f"--junitxml={xml}", *(["-m", "not slow"] if a.quick else []), *extra]
        load0 = os.getloadavg()[0]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                           env={**os.environ, "PYTHONPATH": str(ROOT),
                                "PANELSWEEP_SUITE_CPU": "1"})
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        durations = junit_durations(xml) if xml.exists() else {}
        test_cpu = junit_cpu(xml) if xml.exists() else {}
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    tail = [ln for ln in r.stdout.strip().splitlines() if ln.strip()][-1:] or ["(no output)"]
    res: dict[str, Any] = {
        "command": " ".join(["python", "-m", "pytest", *cmd[3:]]), "exit": r.returncode,
        "result": tail[0].strip("= "), "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
        "tests": len(durations), "load_average": [round(load0, 1), round(os.getloadavg()[0], 1)],
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, Python "
                   f"{platform.python_version()}"}
    print(f"{res['result']}")
    print(f"suite: {wall / 60:.1f} wall min, {cpu / 60:.1f} CPU min ({cpu / wall:.2f} cores busy), "
          f"{len(durations)} tests; machine {res['machine']}; load average "
          f"{res['load_average'][0]} at the start, {res['load_average'][1]} at the end")
    in_tests = sum(test_cpu.values())
    print(f"CPU in the tests {in_tests / 60:.1f} min (the rest: start-up, collection, xdist)")
    top = sorted(durations.items(), key=lambda kv: -kv[1])[:a.top]
    print("    wall       CPU  test")
    for nodeid, s in top:
        c = test_cpu.get(nodeid)
        print(f"{s:8.1f} s {'' if c is None else f'{c:7.1f} s':>9}  {nodeid}")
    per_file: dict[str, float] = {}
    for nodeid, c in test_cpu.items():
        per_file[nodeid.split("::")[0]] = per_file.get(nodeid.split("::")[0], 0.0) + c
    print("CPU per file:")
    for f, c in sorted(per_file.items(), key=lambda kv: -kv[1])[:a.top]:
        print(f"{c:8.1f} s  {f}")
    if a.cpu_json:
        a.cpu_json.write_text(json.dumps(
            {k: round(v, 2) for k, v in sorted(test_cpu.items())}, indent=0) + "\n")
    if a.durations_json:
        a.durations_json.write_text(json.dumps(
            {k: round(v, 1) for k, v in sorted(durations.items()) if v >= 1.0}, indent=0) + "\n")
    if r.returncode not in (0,):
        print(r.stdout[-3000:], file=sys.stderr)
    return r.returncode


if __name__ == "__main__":
    raise SystemExit(main())
