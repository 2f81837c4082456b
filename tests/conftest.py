import os

import pytest

# MAVLink 2 everywhere: pymavlink reads this at import time.
os.environ.setdefault("MAVLINK20", "1")

# Module-scoped fixtures that cost a flight, a bench table or a farm plan: under pytest-xdist
# (`-n auto`, `--dist loadgroup` from pyproject's addopts) the tests sharing one of them go to one
# worker, so it is computed once; every other test is spread over the workers one by one.
_SHARED_FIXTURES = {"rooftop": "rooftop", "by_law": "by_law", "flown": "flown",
                    "table": "table", "metrics": "table", "row": "row", "fig8": "fig8"}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        names = sorted({_SHARED_FIXTURES[n] for n in getattr(item, "fixturenames", ())
                        if n in _SHARED_FIXTURES})
        if names:
            item.add_marker(pytest.mark.xdist_group(f"{item.module.__name__}:{names[0]}"))


@pytest.fixture(autouse=True)
def _private_state_dir(tmp_path_factory: pytest.TempPathFactory,
                       monkeypatch: pytest.MonkeyPatch) -> None:
    """Every test its own state directory (journals, parameters): `fly` resumes a mission it
    finds there (companion/flightdir.py), so nothing leaks from one test, or one test run, into
    another, nor into the user's ~/.local/state."""
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path_factory.mktemp("state")))
