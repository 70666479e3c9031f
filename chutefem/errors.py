"""The two kinds of failure a user can meet, and their exit codes.

Everything that reaches the command line as an error is one of these: a
one-paragraph message naming the field or cause and what to do. Anything else
escaping is a bug in chutefem.
"""


class ChutefemError(Exception):
    """Base class: ``exit_code`` is what the CLI returns."""

    exit_code = 1


class InputError(ChutefemError):
    """A case file, option or table that cannot be used as given (exit 2)."""

    exit_code = 2


class NoSteadyFlowError(InputError):
    """The case has no steady flowing state (outside the flowing window, ...)."""


class SolverError(ChutefemError):
    """A solve that did not converge or produced a non-physical state (exit 1)."""

    exit_code = 1


ECHO_LIMIT = 80  # characters of a user's value that an error message repeats


def clip(text: str, limit: int = ECHO_LIMIT) -> str:
    """``text`` cut to ``limit`` characters for an error message, saying how long it was: a
    value pasted by mistake (a whole file as a name) must not flood the terminal."""
    text = str(text)
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"
