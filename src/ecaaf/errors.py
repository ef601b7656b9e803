"""Exceptions that mean "bad input": the CLI turns each into one line and exit code 2."""


class EcaafError(Exception):
    """Base of all user-facing errors; the message is one readable line."""


class ConfigError(EcaafError, ValueError):
    """A scenario or config file that fails validation."""


class InputError(EcaafError, ValueError):
    """Bad data given to an API or the CLI (a position outside the map, a malformed file...)."""
