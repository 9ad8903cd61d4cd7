"""User-facing errors: one line naming the file, the dotted key and the problem."""

from __future__ import annotations

from pydantic import BaseModel, ValidationError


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


class PrepassError(NlnrcError):
    """A style's prepass failed (not bad input: the command line exits with ``status`` 1). The
    message is one line naming the config file, the style and the error."""

    status = 1


def pydantic_error(e: ValidationError, key: str, model: type[BaseModel] | None = None) -> ConfigError:
    """The first pydantic error as a one-line ConfigError with the dotted path, the value and,
    for unknown keys, the allowed ones."""
    err = e.errors()[0]
    loc = "".join(f"[{x}]" if isinstance(x, int) else f".{x}" for x in err["loc"]).lstrip(".")
    where = (f"{key}{loc}" if loc.startswith("[") else f"{key}.{loc}") if key and loc else (key or loc)
    if err["type"] == "extra_forbidden":
        allowed = ""
        if model is not None and len(err["loc"]) == 1:
            allowed = f" (allowed: {', '.join(model.model_fields)})"
        return ConfigError(f"unknown key {err['loc'][-1]!r}{allowed}", where)
    msg = err["msg"]
    if "input" in err and err["type"] != "missing":
        msg += f", got {err['input']!r}"
    return ConfigError(msg, where)
