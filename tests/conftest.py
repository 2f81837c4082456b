import json
import os
import resource
from pathlib import Path

import pytest

# MAVLink 2 everywhere: pymavlink reads this at import time.
os.environ.setdefault("MAVLINK20", "1")

# Module-scoped fixtures that cost a flight, a bench table or a farm plan: under pytest-xdist
# (`-n auto`, `--dist loadgroup` from pyproject's addopts) the tests sharing one of them go to one
# worker, so it is computed once; every other test is spread over the workers one by one.
_SHARED_FIXTURES = {"rooftop": "rooftop", "by_law": "by_law", "flown": "flown",
                    "table": "table", "metrics": "table", "row": "row", "fig8": "fig8",
                    "flights": "flights", "two_panels": "two_panels", "one_panel": "one_panel",
                    "exhausting": "exhausting", "px4_takeover": "px4_takeover"}


#: seconds each test took in a whole-suite run (`bench/suite.py --durations-json`, from pytest's
#: JUnit XML); only the order of the run depends on it, never what a test checks
_DURATIONS = Path(__file__).parent / "data" / "durations.json"
_SHORT_S = 5.0
#: a test marked slow that the file does not list yet (a new flight): about one tiny mission
_SLOW_GUESS_S = 60.0


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    groups: dict[str, str] = {}
    for item in items:
        names = sorted({_SHARED_FIXTURES[n] for n in getattr(item, "fixturenames", ())
                        if n in _SHARED_FIXTURES})
        if names:
            groups[item.nodeid] = f"{item.module.__name__}:{names[0]}"
            item.add_marker(pytest.mark.xdist_group(groups[item.nodeid]))
    _longest_first(items, groups)


def _longest_first(items: list[pytest.Item], groups: dict[str, str]) -> None:
    """Order the run longest first (a group of tests sharing a fixture by its total), so that
    under xdist (`--dist loadgroup --no-loadscope-reorder`) the long flights start at once and
    the short tests fill in around them, instead of one long flight starting last and running
    alone at the end. A test the durations file does not list counts as a tiny mission's flight
    if marked slow, else it keeps its place among the short ones."""
    try:
        durations: dict[str, float] = json.loads(_DURATIONS.read_text())
    except (OSError, ValueError):
        durations = {}
    cost: dict[str, float] = {}
    first: dict[str, int] = {}
    for i, item in enumerate(items):
        key = groups.get(item.nodeid, item.nodeid)
        closest = getattr(item, "get_closest_marker", lambda _name: None)
        guess = _SLOW_GUESS_S if closest("slow") is not None else 0.0
        cost[key] = cost.get(key, 0.0) + float(durations.get(item.nodeid, guess))
        first.setdefault(key, i)
    # a group's tests stay together (its module fixture is computed once), in their order;
    # the short ones keep the collection's order (module by module)
    items.sort(key=lambda it: (-max(cost[k := groups.get(it.nodeid, it.nodeid)], _SHORT_S),
                               first[k]))


#: bench/suite.py sets it: each test's CPU seconds (this process and the children it waited for,
#: setup to teardown) go into the JUnit XML as the property ``cpu_s``
_RECORD_CPU = os.environ.get("PANELSWEEP_SUITE_CPU") == "1"
_CPU_START = pytest.StashKey[float]()


def _cpu_now() -> float:
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):
    if _RECORD_CPU:
        item.stash[_CPU_START] = _cpu_now()
    return (yield)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    if _RECORD_CPU and call.when == "teardown" and _CPU_START in item.stash:
        # the teardown report carries the properties into the JUnit XML
        item.user_properties.append(("cpu_s", round(_cpu_now() - item.stash[_CPU_START], 2)))
    return (yield)


@pytest.fixture(scope="session", autouse=True)
def _run_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> None:
    """The planner's W_c field cache (mission/fieldcache.py) in one directory per run, shared by
    the xdist workers: the field is built once and every later `plan`/`fly` process of the run
    loads it (~1.5 s of CPU each); never the user's ~/.cache, never a previous run's entry."""
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    mp = pytest.MonkeyPatch()
    mp.setenv("PANELSWEEP_CACHE_DIR", str(root / "panelsweep-cache"))
    yield
    mp.undo()


@pytest.fixture(autouse=True)
def _private_state_dir(tmp_path_factory: pytest.TempPathFactory,
                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Every test its own state directory (journals, parameters): `fly` resumes a mission it
    finds there (companion/flightdir.py), so nothing leaks from one test, or one test run, into
    another, nor into the user's ~/.local/state."""
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path_factory.mktemp("state")))
