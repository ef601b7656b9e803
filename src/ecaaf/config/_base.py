"""Shared pieces of the configuration sections: the strict base model and ITU-R P.1410 tables."""

from __future__ import annotations

import typing
from functools import cache
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, ValidationInfo, field_validator
from pydantic_core import PydanticCustomError

Environment = Literal["suburban", "urban", "dense_urban", "high_rise_urban"]

#: ITU-R P.1410 built-up statistics (alpha, beta /km^2, gamma m) per environment.
ITU_P1410_STATISTICS: dict[str, tuple[float, float, float]] = {
    "suburban": (0.1, 750.0, 8.0),
    "urban": (0.3, 500.0, 15.0),
    "dense_urban": (0.5, 300.0, 20.0),
    "high_rise_urban": (0.5, 300.0, 50.0),
}


def _scalar_kinds(annotation: Any) -> frozenset[str]:
    """The kinds of scalar a field's annotation admits anywhere in it: "number", "bool", "str",
    "other" (a section, an enum ...)."""
    if annotation is type(None):
        return frozenset()
    if annotation is bool:
        return frozenset({"bool"})
    if annotation in (int, float):
        return frozenset({"number"})
    if annotation is str:
        return frozenset({"str"})
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return frozenset().union(*(_scalar_kinds(type(a)) for a in typing.get_args(annotation)))
    if origin is None:
        return frozenset({"other"})
    kinds: set[str] = set()
    for arg in typing.get_args(annotation):
        if arg is not Ellipsis:
            kinds |= _scalar_kinds(arg)
    return frozenset(kinds)


def _leaves(value: Any) -> typing.Iterator[Any]:
    if isinstance(value, list | tuple):
        for v in value:
            yield from _leaves(v)
    else:
        yield value


@cache
def _field_kinds(model: type[BaseModel], name: str) -> frozenset[str]:
    return _scalar_kinds(model.model_fields[name].annotation)


class Section(BaseModel):
    """Strict base: unknown keys are errors (a typo must not silently fall back to a default),
    and a value of the wrong scalar type is an error, not converted: a boolean or a string is
    not a number (``max_speed_mps = true`` would read as 1.0), a number is not a boolean."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)

    @field_validator("*", mode="before")
    @classmethod
    def _strict_scalars(cls, value: Any, info: ValidationInfo) -> Any:
        if info.field_name is None:
            return value
        kinds = _field_kinds(cls, info.field_name)
        if "other" in kinds:
            return value
        for leaf in _leaves(value):
            if isinstance(leaf, bool):
                if "bool" not in kinds:
                    raise PydanticCustomError("strict_type", "Input should be a valid number, not a boolean")
            elif isinstance(leaf, str):
                if "str" not in kinds and "number" in kinds:
                    raise PydanticCustomError("strict_type", "Input should be a valid number, not a string")
                if "str" not in kinds and "bool" in kinds:
                    raise PydanticCustomError(
                        "strict_type", "Input should be a valid boolean (true or false)"
                    )
            elif isinstance(leaf, int | float) and "number" not in kinds and "bool" in kinds:
                raise PydanticCustomError("strict_type", "Input should be a valid boolean (true or false)")
        return value
