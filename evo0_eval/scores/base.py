"""What every score kind provides, the outcome it produces, and the registry by `kind`.

A score kind is one pydantic spec model (the protocol's `score:` block) that also carries its
behaviour: parsing the operator's text, the interactive prompts, validating and describing an
outcome, the metrics a report shows, full marks, how a scene's checks and an import row map
onto it, and its web-console forms (`web_spec`, `api_value`, `parse_api`, `parse_form`,
`prefill`, `needs_stage_rows`). Everything else (operator, sim, import, store, report, web)
asks the spec, never the kind's name.

Adding a kind is one new module in this package, plus at most one template: the console
renders a kind's score inputs from `evo0_eval/web/templates/score/<kind>.html`, and a kind
without one gets `score/_text.html` (one text box, read by `parse_form` -> `parse_text`
here by default). Only a kind that wants its own input widget (radio buttons, per-stage
rows) adds a partial, and then overrides `parse_form`/`prefill` to match its input names.
"""

from __future__ import annotations

import typing
from collections.abc import Callable, Mapping
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict

from evo0_eval.textsafe import excerpt

YES = {"y", "yes", "1", "true", "pass", "success"}
NO = {"n", "no", "0", "false", "fail", "failure"}


class ScoreError(ValueError):
    """An answer or outcome that does not fit the score kind."""


@dataclass(frozen=True)
class Outcome:
    """One scored trial. `success` is the overall binary result (None for ring scores),
    `score` the ring score, `stages` the per-stage results in protocol order."""

    success: bool | None = None
    score: int | None = None
    stages: tuple[bool, ...] | None = None
    tags: tuple[str, ...] = ()
    notes: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


def parse_yes_no(text: str) -> bool:
    t = text.strip().lower()
    if t in YES:
        return True
    if t in NO:
        return False
    raise ScoreError(
        f"answer y or n, not {excerpt(text.strip())}" if text.strip() else "answer y or n"
    )


@dataclass(frozen=True)
class RowScore:
    """A score as an import row gives it: the raw column values, plus the file format's own
    parsers (the importer owns the value syntax; the kind owns which columns it takes)."""

    success: str
    score: str
    stages: Any
    flag: Callable[[str, str], bool]  # (text, what) -> bool
    stage_results: Callable[[Any, list[str]], tuple[bool, ...]]


class Asker(typing.Protocol):
    """The part of the operator terminal a kind's prompts use."""

    def say(self, text: str) -> None: ...

    def ask_until(self, prompt: str, parse: Callable[[str], Any]) -> Any: ...


class ScoreSpec(BaseModel):
    """Base of every score kind's spec. Class flags are what the report branches on."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    if typing.TYPE_CHECKING:
        kind: str  # every kind declares its own Literal field (a field here would be shared)

    ordinal: ClassVar[bool] = False  # reports a mean score, not a success rate
    per_stage: ClassVar[bool] = False  # one success metric per stage (needs stage counts)

    @property
    def metrics(self) -> tuple[str, ...]:
        """Metric names a report shows for a cell; the last is the one compared."""
        raise NotImplementedError

    @property
    def max_score(self) -> int | None:
        return None

    def stage_names(self) -> tuple[str, ...]:
        """Stages stored per outcome (none unless the kind is staged)."""
        return ()

    def parse_text(self, text: str) -> Outcome:
        """The one-string form of `amend --score` and imports."""
        raise NotImplementedError

    def ask(self, term: Asker, previous: Outcome | None = None) -> Outcome:
        """The operator's interactive prompts; with `previous` (an undone trial's answers)
        each prompt says what Enter keeps (see `keeps`/`or_keep`)."""
        raise NotImplementedError

    def check(self, outcome: Outcome) -> None:
        """Raise ScoreError unless `outcome` has exactly this kind's fields, in range."""
        raise NotImplementedError

    def describe(self, outcome: Outcome) -> str:
        raise NotImplementedError

    def full_marks(self, outcome: Outcome) -> bool:
        return bool(outcome.success)

    def from_checks(self, checks: dict[str, Any], **kw: Any) -> Outcome:
        """A scene's check results (success, ring, stage names) as this kind's outcome."""
        raise NotImplementedError

    def scene_problem(self, scene: str, checks: AbstractSet[str], config: Any) -> str | None:
        """Why a scene that computes `checks` (with its task `config`) cannot score this
        kind, or None."""
        raise NotImplementedError

    def from_row(self, row: RowScore) -> dict[str, Any]:
        """Outcome fields from an import row's score columns; ScoreError when they do not fit."""
        raise NotImplementedError

    # The web console (evo0_eval/web): the JSON and form shapes of this kind's score.

    @property
    def needs_stage_rows(self) -> bool:
        """Whether a stored outcome's per-stage rows belong to its score (read them back)."""
        return bool(self.stage_names())

    def web_spec(self) -> dict[str, Any]:
        """How to score, for a script or the page: `kind` plus what its inputs need."""
        return {"kind": self.kind}

    def api_value(self, outcome: Outcome) -> Any:
        """The API's JSON form of a score (the default: overall success as a bool)."""
        return bool(outcome.success)

    def parse_api(self, value: Any) -> Outcome:
        """A JSON score from the API body; by default the kind's one-string text form."""
        if not isinstance(value, str):
            kind = self.web_spec()["kind"]
            raise ScoreError(f"a {kind} score is a string, as `amend --score` takes it")
        return self.parse_text(value)

    def parse_form(self, form: Mapping[str, Any]) -> Outcome:
        """The page's inputs; by default the one `score` text box of score/_text.html."""
        return self.parse_text(str(form.get("score") or ""))

    def prefill(self, outcome: Outcome) -> dict[str, str]:
        """Form values re-selecting a previous (undone) outcome; none by default (the text
        box starts empty, as a kind's text form need not be derivable from its outcome)."""
        return {}


_KINDS: dict[str, type[ScoreSpec]] = {}


def register(cls: type[ScoreSpec]) -> type[ScoreSpec]:
    """Class decorator: the kind's name is its `kind` field's Literal value."""
    (name,) = typing.get_args(cls.model_fields["kind"].annotation)
    if name in _KINDS:
        raise ValueError(f"score kind {name!r} is already registered by {_KINDS[name].__name__}")
    _KINDS[name] = cls
    return cls


def kinds() -> tuple[str, ...]:
    return tuple(_KINDS)


def spec_classes() -> tuple[type[ScoreSpec], ...]:
    return tuple(_KINDS.values())


def kind_class(name: str) -> type[ScoreSpec]:
    """The spec class of a kind; an unknown name gets a did-you-mean and the known kinds."""
    try:
        return _KINDS[name]
    except (KeyError, TypeError):
        from evo0_eval.suggest import did_you_mean

        hint = did_you_mean(name, list(_KINDS))
        raise ScoreError(
            f"unknown score kind {excerpt(str(name))}{hint}; known: {', '.join(_KINDS)}"
        ) from None


def keeps(old: Any) -> str:
    """The prompt suffix that says what an empty answer keeps."""
    if old is None:
        return ""
    return f" (Enter keeps {'y' if old is True else 'n' if old is False else old})"


def or_keep(parse: Callable[[str], Any], old: Any) -> Callable[[str], Any]:
    """`parse`, except that an empty answer keeps `old` (when there is one)."""
    return parse if old is None else (lambda t: old if t.strip() == "" else parse(t))
