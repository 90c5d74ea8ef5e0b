"""Published results as typed reference data (``protocols/reference/NAME.yaml``).

A reference file holds a paper's tables as counts per cell (k successes of n trials) or, for
ring scores, the published mean; the loader checks each count against the printed percent so
a transcription error fails loudly. ``reference_rows`` flattens it into tidy rows for
``evo0-eval reference show`` and ``report --reference``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import Ident

PERCENT_TOLERANCE = 0.05
"""Percentage points a printed percent may differ from 100*k/n (papers round to 1-2 decimals)."""

MEAN_TOLERANCE = 0.005
"""How far a stored ring mean may be from percent * max / 100."""


class Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Source(Model):
    citation: str | None = None
    url: str | None = None
    locator: str = Field(description="Where in the source: table, section, file")


class BinaryResult(Model):
    k: int = Field(ge=0)
    n: int = Field(ge=1)
    percent: float = Field(ge=0, le=100, description="The percent as printed in the source")

    @model_validator(mode="after")
    def _consistent(self) -> BinaryResult:
        if self.k > self.n:
            raise ValueError(f"k={self.k} exceeds n={self.n}")
        exact = 100 * self.k / self.n
        if abs(exact - self.percent) > PERCENT_TOLERANCE:
            raise ValueError(
                f"{self.k}/{self.n} = {exact:.2f}% does not match the published {self.percent}%"
            )
        return self


class ScoreResult(Model):
    """A published mean score without per-trial scores (no count test is possible)."""

    mean: float = Field(ge=0)
    percent: float = Field(ge=0, le=100, description="Mean as percent of the maximum, as printed")
    n: int = Field(ge=1)


Result = BinaryResult | ScoreResult


class Entry(Model):
    task: Ident
    condition: Ident | None = None
    level: Ident | None = None
    metric: Ident = Field("success", description="success, score (rings) or a stage name")
    score_max: int | None = Field(None, ge=1, description="Maximum ring score; metric score only")
    results: dict[Ident, Result] = Field(min_length=1)

    @model_validator(mode="before")
    @classmethod
    def _implicit_level(cls, data: Any) -> Any:
        """A condition without levels has one level named after it, as in protocols."""
        if isinstance(data, dict) and data.get("condition") and not data.get("level"):
            data = {**data, "level": data["condition"]}
        return data

    @model_validator(mode="after")
    def _kinds_match(self) -> Entry:
        if self.level is not None and self.condition is None:
            raise ValueError("level given without condition")
        is_score = self.metric == "score"
        if is_score != (self.score_max is not None):
            raise ValueError("metric 'score' and score_max go together")
        for policy, res in self.results.items():
            if is_score != isinstance(res, ScoreResult):
                want = "mean/percent/n" if is_score else "k/n/percent"
                raise ValueError(f"policy {policy!r}: metric {self.metric!r} needs {want}")
            if is_score:
                _check_mean(policy, res, self.score_max)  # type: ignore[arg-type]  # ScoreResult, max set
        return self

    @property
    def key(self) -> tuple[str, str | None, str | None, str]:
        return (self.task, self.condition, self.level, self.metric)


def _check_mean(policy: str, res: ScoreResult, score_max: int) -> None:
    implied = res.percent * score_max / 100
    if res.mean > score_max or abs(res.mean - implied) > MEAN_TOLERANCE:
        raise ValueError(
            f"policy {policy!r}: mean {res.mean} does not match {res.percent}% of {score_max}"
        )


class PublishedAverage(Model):
    """A published summary column, kept as printed: descriptive, never tested."""

    note: str
    percent: dict[Ident, float]


class Table(Model):
    id: Ident
    title: str
    protocol: str | None = Field(None, description="Name of the shipped protocol it matches")
    baseline: Ident
    source: Source
    entries: list[Entry] = Field(min_length=1)
    published_average: PublishedAverage | None = None
    assumed_n: bool = Field(
        False,
        description="The trial counts are not published; n is an "
        "assumption (reports print 'assumed n')",
    )

    @model_validator(mode="after")
    def _checks(self) -> Table:
        seen: set[tuple[str, str | None, str | None, str]] = set()
        for e in self.entries:
            if e.key in seen:
                raise ValueError(f"duplicate entry {e.key}")
            seen.add(e.key)
            if self.baseline not in e.results:
                raise ValueError(f"entry {e.key} has no result for baseline {self.baseline!r}")
        return self


class Reference(Model):
    schema_version: Literal[1] = 1
    name: Ident
    title: str
    source: Source
    policies: dict[Ident, str] = Field(min_length=1, description="Policy id -> display name")
    tables: list[Table] = Field(min_length=1)

    @model_validator(mode="after")
    def _known_policies(self) -> Reference:
        ids = [t.id for t in self.tables]
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicate table id in {ids}")
        for t in self.tables:
            named = {t.baseline, *(p for e in t.entries for p in e.results)}
            if t.published_average:
                named |= set(t.published_average.percent)
            unknown = sorted(named - set(self.policies))
            if unknown:
                raise ValueError(f"table {t.id!r}: unknown policy {unknown[0]!r}")
        return self

    def table(self, table_id: str) -> Table:
        for t in self.tables:
            if t.id == table_id:
                return t
        raise UserError(
            f"reference {self.name!r} has no table {table_id!r} "
            f"(tables: {', '.join(t.id for t in self.tables)})"
        )


@dataclass(frozen=True)
class ReferenceRow:
    """One published cell for one policy: value is a rate in 0..1, or the mean ring score."""

    table: str
    task: str
    condition: str | None
    level: str | None
    metric: str
    policy: str
    k: int | None  # None for ring means (no integer count was published)
    n: int
    value: float
    percent: float  # as printed in the source
    score_max: int | None
    source: str


def reference_dirs() -> list[Path]:
    """Where reference files live: the repo's protocols/reference, then packaged data."""
    pkg = Path(__file__).resolve().parents[2]  # evo0_eval/
    return [pkg.parent / "protocols" / "reference", pkg / "data" / "protocols" / "reference"]


def reference_names() -> list[str]:
    names = {p.stem for d in reference_dirs() if d.is_dir() for p in d.glob("*.yaml")}
    return sorted(names)


def _find(name: str) -> Path:
    as_path = Path(name)
    if as_path.suffix in (".yaml", ".yml"):
        if as_path.is_file():
            return as_path
        raise UserError(f"reference file not found: {name}")
    for d in reference_dirs():
        candidate = d / f"{name}.yaml"
        if candidate.is_file():
            return candidate
    available = ", ".join(reference_names()) or "none"
    raise UserError(f"unknown reference {name!r} (available: {available})")


def load_reference(name: str = "evo0-paper") -> Reference:
    """Load a shipped reference by name (or a .yaml path); every problem is a UserError."""
    import yaml

    path = _find(name)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise UserError(f"cannot read reference: {exc}".replace("\n", " "), str(path)) from None
    try:
        return Reference.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in err['loc']) or '(top)'}: {err['msg']}"
            for err in exc.errors()
        )
        raise UserError(f"invalid reference: {problems}", str(path)) from None


def reference_rows(ref: Reference) -> list[ReferenceRow]:
    """Tidy rows in table and entry order, the table's baseline first within each entry."""
    rows: list[ReferenceRow] = []
    for table in ref.tables:
        for e in table.entries:
            order = [table.baseline, *(p for p in e.results if p != table.baseline)]
            for policy in order:
                rows.append(_row(table, e, policy, e.results[policy]))
    return rows


def _row(table: Table, e: Entry, policy: str, res: Result) -> ReferenceRow:
    if isinstance(res, BinaryResult):
        k: int | None = res.k
        value = res.k / res.n
    else:
        k, value = None, res.mean
    return ReferenceRow(
        table=table.id,
        task=e.task,
        condition=e.condition,
        level=e.level,
        metric=e.metric,
        policy=policy,
        k=k,
        n=res.n,
        value=value,
        percent=res.percent,
        score_max=e.score_max,
        source=table.source.locator,
    )
