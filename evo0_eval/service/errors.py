"""The service's refusals, each one line (UserError): the faces map them to their own form
(the terminal prints them, the API answers 404 / 409 / 422, the pages re-render)."""

from __future__ import annotations

from evo0_eval.errors import UserError


class NotFound(UserError):
    """No such trial in this campaign (404)."""


class Conflict(UserError):
    """The trial is not pending or not the one to run now, the lease was lost, nothing to
    undo (409)."""


class KeyReused(Conflict):
    """A submission key sent again with a different body: the API answers 422 (the pages,
    which mint a key per form, show it as a conflict)."""
