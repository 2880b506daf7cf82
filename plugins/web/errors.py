"""HTTP statuses for the errors of the API: each a LiproError with one sentence and a status."""

from __future__ import annotations

from lipro_core.errors import LiproError


class HttpError(LiproError):
    """A request the server refuses; ``status`` is the HTTP status it answers with."""

    status = 400


class BadRequest(HttpError):
    status = 400


class Unauthorized(HttpError):
    status = 401


class NotFound(HttpError):
    status = 404


class Conflict(HttpError):
    status = 409


class TooLarge(HttpError):
    status = 413


def status_of(error: LiproError) -> int:
    """The status of any LiproError: its own, else 422 (the job or input does not validate)."""
    return int(getattr(error, "status", 422))
