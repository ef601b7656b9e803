"""Exceptions that mean "bad input": the CLI turns each into one line and exit code 2."""

import math


class EcaafError(Exception):
    """Base of all user-facing errors; the message is one readable line."""


class ConfigError(EcaafError, ValueError):
    """A scenario or config file that fails validation."""


class InputError(EcaafError, ValueError):
    """Bad data given to an API or the CLI (a position outside the map, a malformed file...)."""


def check_numbers(
    owner: str, obj: object, positive: tuple[str, ...] = (), non_negative: tuple[str, ...] = ()
) -> None:
    """Raise :class:`InputError` naming ``owner.attribute`` and its range unless each named
    attribute of ``obj`` is a finite number, > 0 (``positive``) or >= 0 (``non_negative``)."""
    for name in (*positive, *non_negative):
        v = getattr(obj, name)
        strict = name in positive
        number = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        if not (number and (v > 0 if strict else v >= 0)):
            raise InputError(
                f"{owner}.{name} must be a finite number {'> 0' if strict else '>= 0'}, got {v!r}"
            )
