"""The exceptions of skillfield: each carries the message the CLI prints for the same error."""

import builtins


class SkillfieldError(Exception):
    """Anything that went wrong in skillfield (the base of the others)."""


class NotRunningError(SkillfieldError):
    """Nothing answers in the namespace: no arbiter (or no launcher) runs there."""


class InvalidInputError(SkillfieldError, ValueError):
    """Bad input, named: an unknown field, a wrong-sized array, NaN, a bad file or option."""


class RefusedError(SkillfieldError):
    """The system refused: the arbiter refused a skill, the launcher a request."""


class TimeoutError(SkillfieldError, builtins.TimeoutError):  # noqa: A001 (the package's own)
    """Something did not happen in time (a skill that did not join, a system that did not start)."""


class FailedError(SkillfieldError):
    """A process ended before it did what was asked (a skill that died before joining)."""


__all__ = [
    "SkillfieldError",
    "NotRunningError",
    "InvalidInputError",
    "RefusedError",
    "TimeoutError",
    "FailedError",
]
