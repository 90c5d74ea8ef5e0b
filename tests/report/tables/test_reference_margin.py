"""The reproduction check's margin is the protocol's (issue 22, item 10a): declared in
`analysis: {equivalence_margin: ...}` before trial 1; `report --margin` only adds a note
labelled exploratory and moves no verdict (it used to make every paper cell "equivalent")."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from evo0_eval.protocol.analysis_plan import Analysis
from evo0_eval.report.tables.reference import load_reference
from evo0_eval.report.tables.reference_report import attach_reference, reference_report


@pytest.fixture(scope="module")
def ref():
    return load_reference("evo0-paper")


def _paper(ref, analysis: dict | None = None):
    """The paper's own counts as a campaign report, each cell checked against itself."""
    rep = reference_report(ref, rng=np.random.default_rng(0))
    if analysis is not None:
        rep.tables = [replace(t, analysis={**t.analysis, **analysis}) for t in rep.tables]
    return rep


def _verdicts(rep) -> dict[tuple, str]:
    return {
        (c.table, c.task, c.condition, c.level, c.metric, c.policy): c.reference.verdict
        for c in rep.cells
        if c.reference is not None and c.reference.tost_p is not None
    }


def test_the_protocol_declares_the_margin(ref) -> None:
    narrow = _verdicts(attach_reference(_paper(ref), ref))
    wide = _verdicts(attach_reference(_paper(ref, {"equivalence_margin": 0.6}), ref))
    assert narrow and set(narrow) == set(wide)
    assert "equivalent" not in narrow.values()  # 10-15 trials cannot show +-15 points
    assert set(wide.values()) == {"equivalent"}  # identical counts, +-60 points
    margins = {c.reference.margin for c in attach_reference(_paper(ref), ref).cells if c.reference}
    assert margins == {0.15}


def test_a_report_flag_adds_a_labelled_view_and_moves_no_verdict(ref) -> None:
    plain = attach_reference(_paper(ref), ref)
    flagged = attach_reference(_paper(ref), ref, exploratory_margin=0.6)
    assert _verdicts(flagged) == _verdicts(plain)
    notes = [n for n in flagged.notes if n.startswith("exploratory, not pre-registered")]
    assert notes and all("--margin 0.6" in n and "+-15 points" in n for n in notes)
    assert not [n for n in plain.notes if n.startswith("exploratory")]


def test_schema_takes_the_margin_and_keeps_old_protocols_hash() -> None:
    assert Analysis.model_validate({"equivalence_margin": 0.3}).equivalence_margin == 0.3
    with pytest.raises(ValueError, match="equivalence_margin"):
        Analysis.model_validate({"equivalence_margin": 1.5})
    dumped = Analysis.model_validate({"alpha": 0.01}).model_dump(mode="json")
    assert dumped["alpha"] == 0.01 and "equivalence_margin" not in dumped  # unset: same hash
    assert Analysis(equivalence_margin=0.2).model_dump(mode="json")["equivalence_margin"] == 0.2
