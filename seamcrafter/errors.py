"""Errors the library raises. The CLI turns them into one-line messages and exit codes."""

from __future__ import annotations


class SeamcraftError(Exception):
    """Base class: something about an input or output is wrong.

    ``path`` names the file at fault (or None), ``problem`` says what is wrong in a few words.
    ``str(err)`` is the one line a user sees: ``"<path>: <problem>"``.
    """

    def __init__(self, path, problem: str):
        self.path = None if path is None else str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path else problem)

    def __reduce__(self):
        # pickled as (path, problem), not as its one message: an error raised in a worker
        # process comes back as itself
        return self.__class__, (self.path, self.problem)


class MeshError(SeamcraftError):
    """A mesh file is missing, unreadable, or not a usable triangle mesh."""


class SeamsFileError(SeamcraftError):
    """A seams file is unreadable, malformed, or does not belong to the mesh it is used with."""


class OutputError(SeamcraftError):
    """An output file cannot be written."""
