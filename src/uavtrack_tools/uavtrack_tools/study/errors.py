"""The study room's one error for bad input (exit status 2): it names the key, file or address at fault."""

from __future__ import annotations


class StudyError(ValueError):
    """A spec, grid key, controller, study directory or scheduler address a study cannot use; ``key`` names it."""

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key
