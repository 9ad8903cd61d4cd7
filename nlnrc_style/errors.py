"""User-facing errors: one line naming the file, the dotted key and the problem."""

from __future__ import annotations


class NlnrcError(Exception):
    """Base class of errors caused by bad input; the CLI prints them as one line, exit status 2."""


class ConfigError(NlnrcError):
    """A bad value in a scene or run config.

    Parameters
    ----------
    problem : str
        What is wrong, e.g. ``"must be > 0, got -1"``.
    key : str, optional
        Dotted path of the offending key, e.g. ``"shapes.floor.bsdf.alpha"``.
    source : str, optional
        The file the value came from (or ``"<dict>"``).
    """

    def __init__(self, problem: str, key: str | None = None, source: str | None = None):
        self.problem = problem
        self.key = key
        self.source = source
        super().__init__(self.format())

    def format(self) -> str:
        where = []
        if self.source:
            where.append(str(self.source))
        if self.key:
            where.append(self.key)
        prefix = ": ".join(where)
        return f"{prefix}: {self.problem}" if prefix else self.problem

    def with_source(self, source: str) -> "ConfigError":
        """Return a copy that names ``source`` as the file (keeps an already-set source)."""
        return ConfigError(self.problem, self.key, self.source or source)
