"""Errors that reach the user as one line: bad input (exit 2) or an internal failure (exit 1)."""

from __future__ import annotations

import os
from pathlib import Path


class UserError(Exception):
    """Bad input from the user: a file, an argument, a document.

    The CLI prints ``npr-cluster: <message>`` and exits with status 2, without a
    traceback. The message must name what is wrong (the field, the file, the
    value).
    """

    exit_code = 2


class InternalError(Exception):
    """The program cannot do its work here, through no fault of the input.

    A missing or too old GL, a shader that does not build: the CLI prints
    ``npr-cluster: internal failure: <message>`` and exits with status 1, so
    scripts can tell it from bad input (status 2).
    """

    exit_code = 1


class WriteFailed(UserError):
    """The machine refused to store an output: a full disk, a folder removed meanwhile.

    One line naming the file and the cause, like a UserError, but exit status 1:
    the input was good, the same command succeeds where there is room.
    """

    exit_code = 1


def check_writable(path: str | Path, label: str = "output") -> Path:
    """Fail early (before any work) when ``path`` cannot be written.

    ``label`` names the file in the message (``output``, ``--state``).
    """
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise UserError(f"{label} '{path}' is a folder")
    if not parent.is_dir():
        raise UserError(f"{label} folder '{parent}' does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"{label} folder '{parent}' is not writable")
    if path.exists() and not os.access(path, os.W_OK):
        raise UserError(f"{label} file '{path}' is not writable")
    return path
