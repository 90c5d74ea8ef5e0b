"""The report's failure-tag breakdown: how many failed trials carry each tag, per policy.

No SQL of its own: `report_counts.main_query` groups trials by their cached current tags too
(migration 0007), and its grouped rows are fed here one by one, so the tag counts cost no
second scan of trials and no join to outcomes."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

TagCount = tuple[int, str, str, int, int, int]
"""(campaign, policy, tag, failed trials with the tag, failed trials, scored trials)."""


@dataclass
class TagFold:
    """Per campaign and policy: scored and failed trials and each tag's failed trials.
    A tag counts once per trial; failed means success is false (ring scores have no
    failure); tags on successes are recorded but are no failure's."""

    totals: dict[tuple[int, str], list[int]] = field(default_factory=dict)
    tags: dict[tuple[int, str], dict[str, int]] = field(default_factory=dict)
    _parsed: dict[str, list[str]] = field(default_factory=dict)

    def add(
        self, cid: int, policy: str, success: bool | None, tags: str | None, count: int
    ) -> None:
        """One grouped row of done trials."""
        tot = self.totals.setdefault((cid, policy), [0, 0])
        tot[0] += count
        if success is not False:  # NULL (ring score) or a success: no failure
            return
        tot[1] += count
        if tags:
            per = self.tags.setdefault((cid, policy), {})
            for tag in self._distinct(tags):
                per[tag] = per.get(tag, 0) + count

    def _distinct(self, raw: str) -> list[str]:
        """The tags of one cached text, each once (parsed once per distinct text)."""
        if raw not in self._parsed:
            listed = json.loads(raw)
            self._parsed[raw] = (
                list(dict.fromkeys(str(x) for x in listed)) if isinstance(listed, list) else []
            )
        return self._parsed[raw]

    def rows(self) -> tuple[TagCount, ...]:
        """In (campaign, policy) order; within a policy, most frequent tag first."""
        return tuple(
            (cid, policy, tag, count, self.totals[(cid, policy)][1], self.totals[(cid, policy)][0])
            for (cid, policy), per in sorted(self.tags.items())
            for tag, count in sorted(per.items(), key=lambda kv: (-kv[1], kv[0]))
        )
