"""review: a second rater's blind re-scoring of a campaign's completed trials at the
terminal (the workflow is service.review's, the prompts backends.review's)."""

from __future__ import annotations

from typing import Annotated

import typer

from evo0_eval.cli.options import DbOption
from evo0_eval.errors import UserError


def review(
    campaign: Annotated[
        int | None, typer.Option("--campaign", help="The campaign whose trials to review.")
    ] = None,
    rater: Annotated[
        str | None, typer.Option("--rater", help="Who reviews (stored with every score).")
    ] = None,
    db: DbOption = None,
) -> None:
    """Blind review by a second rater: score CAMPAIGN's completed trials again, in a fresh
    random order under fresh codes, without the policy or the first score. Resumable."""
    from evo0_eval.backends.review import ENDED, INTERRUPTED, ReviewSession
    from evo0_eval.backends.terminal import Terminal
    from evo0_eval.service.review import ReviewService, rater_name
    from evo0_eval.store.schema.db import open_store

    if campaign is None:
        raise UserError("name the campaign to review: --campaign N", location="--campaign")
    name = rater_name(rater)
    term = Terminal()
    with open_store(db, create=False) as store:
        session = ReviewSession(ReviewService(store, campaign, name), term)
        try:
            session.run()
        except EOFError:
            term.say(ENDED)
        except KeyboardInterrupt:
            term.say("")
            term.say(INTERRUPTED)
            raise typer.Exit(130) from None


def register(app: typer.Typer) -> None:
    app.command("review")(review)
