"""Domain errors raised by the numerical core (all are ``ValueError`` subclasses)."""

from __future__ import annotations

Loc = tuple[str | int, ...]


class PidlabError(ValueError):
    """A problem with what the caller asked for.

    Parameters
    ----------
    msg : str
        A sentence a student understands: what is wrong and what is expected.
    loc : tuple of str or int
        Path of the offending field inside the request body, e.g.
        ``("scenario", "x0")``; empty when the problem is not tied to one field.
    """

    def __init__(self, msg: str, loc: Loc = ()) -> None:
        super().__init__(msg)
        self.msg = msg
        self.loc: Loc = tuple(loc)

    def at(self, *prefix: str | int) -> PidlabError:
        """Return the same error with ``prefix`` put in front of its location."""
        self.loc = tuple(prefix) + self.loc
        return self


class DimensionError(PidlabError):
    """An array has the wrong shape for the plant (python-control's ``ControlDimension``)."""


class ParameterError(PidlabError):
    """A value is out of its allowed range (non-positive dt, zero Jacobian, ...)."""


class UnknownPlantError(PidlabError):
    """No plant with that id is in the catalog."""
