"""Exceptions raised by formation-mpc; each names what is wrong and where.

Every error the package raises on purpose derives from :class:`FormationMPCError`, so one
``except FormationMPCError`` catches them all. Each also derives from the built-in exception
of its nature (``ValueError`` for a bad value, ``TypeError`` for a wrong call,
``RuntimeError`` for a numerical failure, ``ImportError`` for a missing optional package), so
code written against the built-in classes keeps working.
"""

from __future__ import annotations

__all__ = [
    "ConfigurationError",
    "ExternalToolError",
    "FormationMPCError",
    "LeaderError",
    "MissingExtraError",
    "OutputError",
    "ResultsError",
    "ScenarioError",
    "SingularGeometryError",
    "SolverError",
    "UsageError",
    "check_kinds",
]


class FormationMPCError(Exception):
    """Base class of the package's errors."""


class ConfigurationError(FormationMPCError, ValueError):
    """A setting or an argument is invalid; ``field`` names it with a dotted path (``mpc.P``)."""

    def __init__(self, field: str, problem: str) -> None:
        super().__init__(f"{field}: {problem}")
        self.field = field
        self.problem = problem


class ScenarioError(FormationMPCError, ValueError):
    """A scenario document failed validation; ``problems`` lists ``(field, message)`` pairs."""

    def __init__(self, problems: list[tuple[str, str]], source: str | None = None) -> None:
        self.problems = list(problems)
        self.source = source
        prefix = f"{source}: " if source else ""
        lines = [f"{prefix}{field}: {msg}" for field, msg in self.problems]
        super().__init__("\n".join(lines) if lines else f"{prefix}invalid scenario")


class SingularGeometryError(FormationMPCError, ArithmeticError):
    """The formation geometry makes ``G`` singular (for example coincident robots)."""


class UsageError(FormationMPCError, TypeError):
    """A function of the package was called the wrong way (say, with too many arguments)."""


class LeaderError(FormationMPCError, ValueError):
    """A leader object raised, or returned samples of the wrong number or shape.

    Raised where the controller asks a user's leader (anything with ``sample(times)``) for
    its preview; ``leader`` is the name of the leader's type, which the message starts with.
    """

    def __init__(self, leader: str, problem: str) -> None:
        super().__init__(f"leader {leader}: {problem}")
        self.leader = leader
        self.problem = problem


class SolverError(FormationMPCError, RuntimeError):
    """The optimizer, or a numeric function of the problem, failed to evaluate."""


class ResultsError(FormationMPCError, ValueError):
    """A results folder or one of its files cannot be read; ``path`` names it."""

    def __init__(self, path: str, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = path
        self.problem = problem


class MissingExtraError(FormationMPCError, ImportError):
    """An optional extra of the package is not installed; the message says how to get it.

    Args:
        extra: The extra's name (``runtime``, ``sweep``, ...).
        missing: The distributions that could not be imported, e.g. ``("eclipse-zenoh",)``;
            the first is also the ``name`` of the ``ImportError``.

    Attributes:
        extra: The extra's name.
        missing: The missing distributions (may be empty).
    """

    def __init__(self, extra: str, missing: tuple[str, ...] = ()) -> None:
        message = f"the {extra!r} extra is needed: pip install 'formation-mpc[{extra}]'"
        if missing:
            message = f"{message} (missing: {', '.join(missing)})"
        super().__init__(message, name=missing[0] if missing else None)
        self.extra = extra
        self.missing = tuple(missing)


class OutputError(FormationMPCError, OSError):
    """A place results are written to cannot take them; ``path`` names it.

    Raised at the door (the folder is a file, is not writable, lacks room for the run's
    expected size, is in use by another run) and when a write fails midway (a full disk, a
    read-only file system). It is also an :class:`OSError`, so code that catches those keeps
    working.
    """

    def __init__(self, path: str, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = path
        self.problem = problem

    def __str__(self) -> str:
        return f"{self.path}: {self.problem}"


class ExternalToolError(FormationMPCError, RuntimeError):
    """An external program the package runs (``ffmpeg``) is missing or failed."""


def check_kinds(*parts: tuple[str, object, type]) -> None:
    """Each ``(name, value, kind)``: ``value`` is a ``kind``, else a :class:`ConfigurationError`.

    For the parts a constructor is given (``("settings", settings, MPCSettings)``): the
    error names the argument and the two types, where using it would raise an
    ``AttributeError`` far from the call.
    """
    for name, value, kind in parts:
        if not isinstance(value, kind):
            raise ConfigurationError(
                name, f"must be a {kind.__name__}, got a {type(value).__name__}"
            )
