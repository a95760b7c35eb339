"""Errors a user can cause, and how they are reported.

Every error that bad input can provoke (a missing file, a truncated SNIRF or
MCAP, NaNs, an unbalanced design, an unknown config key) is raised as
:class:`UserError`. The command-line layer prints its one-line message and
exits with status 2, without a traceback.
"""

from __future__ import annotations

from os import PathLike


class UserError(Exception):
    """An error caused by the user's input, reported as one line.

    Parameters
    ----------
    message : str
        What is wrong.
    path : str or PathLike, optional
        The file or folder concerned; named first in the message.
    hint : str, optional
        What the user can do about it.
    """

    def __init__(
        self, message: str, *, path: str | PathLike | None = None, hint: str | None = None
    ) -> None:
        self.message = message
        self.path = None if path is None else str(path)
        self.hint = hint
        super().__init__(self.one_line())

    def one_line(self) -> str:
        """The message as a single line: ``PATH: MESSAGE; HINT``."""
        text = self.message if self.path is None else f"{self.path}: {self.message}"
        if self.hint:
            text = f"{text}; {self.hint}"
        return " ".join(text.split())
