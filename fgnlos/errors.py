"""Errors a user can cause. Each renders as one line naming file/line/key."""

from __future__ import annotations


class FgnlosError(Exception):
    """Base class for user-facing errors: ``str(err)`` is the one line shown."""


class InputError(FgnlosError):
    """Malformed or missing input data.

    Parameters
    ----------
    path : file that is wrong (or None)
    message : what is wrong
    line : 1-based line number inside ``path`` (or None)
    """

    def __init__(self, path, message: str, line: int | None = None):
        self.path = None if path is None else str(path)
        self.line = line
        self.message = message
        where = self.path or "<input>"
        if line is not None:
            where = f"{where}:{line}"
        super().__init__(f"{where}: {message}")

    def __reduce__(self):  # picklable across worker processes
        return (InputError, (self.path, self.message, self.line))


class ConfigError(FgnlosError):
    """A configuration key that does not exist or has a wrong value."""

    def __init__(self, key: str, message: str, source: str | None = None):
        self.key = key
        self.message = message
        self.source = source
        prefix = f"{source}: " if source else ""
        super().__init__(f"{prefix}config key '{key}': {message}")

    def __reduce__(self):
        return (ConfigError, (self.key, self.message, self.source))
