"""Errors meant for people: one clear sentence, no traceback unless --debug."""

from __future__ import annotations


class LiproError(Exception):
    """A problem with the user's input or machine that the user can fix.

    The message is one sentence naming the file, line, key or value and what
    would be valid. The CLI prints it without a traceback and exits non-zero.
    """

    exit_code = 2


class ModelError(LiproError):
    """A P3D script, STL file or Model that cannot be used."""


class SettingsError(LiproError):
    """An unknown setting, a wrong type, or a value out of range."""


class MachineError(LiproError):
    """The printer or projector failed, refused a job, or stopped answering."""

    exit_code = 3


class Cancelled(LiproError):
    """The job was stopped by the user (Ctrl-C) or a cancel request."""

    exit_code = 130
