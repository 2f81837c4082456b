"""Every number of a mission or airframe file has a physical range, stated in the docs.

Walks the pydantic models (mission.schema.MissionSpec, mission.airframe.Airframe): every int or
float field (inside unions, optionals, tuples) must carry a lower and an upper bound, and
examples/README.md must state exactly that range in its table (issue 13).
"""

from __future__ import annotations

import types
import typing
from collections.abc import Iterator
from pathlib import Path

import annotated_types as at
import pytest
from pydantic import BaseModel

from mission.airframe import Airframe
from mission.schema import MissionSpec

README = Path(__file__).resolve().parents[2] / "examples" / "README.md"


def _leaves(tp: object, meta: tuple = ()) -> Iterator[tuple[type, tuple]]:
    origin = typing.get_origin(tp)
    if origin is typing.Annotated:
        base, *extra = typing.get_args(tp)
        more = [m for e in extra for m in getattr(e, "metadata", [e])]
        yield from _leaves(base, (*meta, *more))
    elif origin in (typing.Union, types.UnionType):
        for a in typing.get_args(tp):
            yield from _leaves(a, meta)
    elif origin is tuple:
        for a in typing.get_args(tp):
            yield from _leaves(a)
    elif tp in (int, float):
        yield tp, meta


def _model_of(tp: object) -> type[BaseModel] | None:
    for a in (tp, *typing.get_args(tp)):
        if typing.get_origin(a) is typing.Annotated:
            a = typing.get_args(a)[0]
        if isinstance(a, type) and issubclass(a, BaseModel):
            return a
        if typing.get_origin(a) is list:
            return _model_of(typing.get_args(a)[0])
    return None


def numeric_fields(model: type[BaseModel], prefix: str = "") -> Iterator[tuple[str, str]]:
    """(dotted field, interval) for every number of ``model``, e.g. ('panels.width_m',
    '(0, 10]'); a field with no lower or upper bound gets '?' on that side."""
    for name, f in model.model_fields.items():
        sub = _model_of(f.annotation)
        if sub is not None:
            yield from numeric_fields(sub, f"{prefix}{name}.")
            continue
        seen = set()
        for _t, meta in _leaves(f.annotation, tuple(f.metadata)):
            lo = hi = "?"
            lb, rb = "[", "]"
            for m in meta:
                if isinstance(m, at.Ge):
                    lo = f"{m.ge:g}"
                elif isinstance(m, at.Gt):
                    lo, lb = f"{m.gt:g}", "("
                elif isinstance(m, at.Le):
                    hi = f"{m.le:g}"
                elif isinstance(m, at.Lt):
                    hi, rb = f"{m.lt:g}", ")"
            rng = f"{lb}{lo}, {hi}{rb}"
            if rng not in seen:
                seen.add(rng)
                yield f"{prefix}{name}", rng


FIELDS = [*numeric_fields(MissionSpec), *(("airframe " + k, v)
                                           for k, v in numeric_fields(Airframe))]


@pytest.mark.parametrize("field,rng", FIELDS, ids=[f for f, _ in FIELDS])
def test_every_number_has_both_bounds_and_the_readme_states_them(field, rng):
    assert "?" not in rng, f"{field} has no {'lower' if rng[1] == '?' else 'upper'} bound"
    assert f"| `{field.removeprefix('airframe ')}` | {rng} |" in README.read_text(), \
        f"examples/README.md does not state {field} {rng}"
