"""Planning at the alpha that decides (issue 22, item 8): a secondary cell is called better
only after Holm, so `plan --power`'s rows and the report's "could detect only ..." sentences
give the figure at the Holm family's first step beside (plan) or instead of (report) the
unadjusted one."""

from __future__ import annotations

import json

from evo0_eval.protocol.schema import Protocol
from evo0_eval.stats.planning import family_size, plan_power
from evo0_eval.stats.power import mde
from tests.conftest import cli
from tests.report.test_decisions import proto, report_of


def _five_cells() -> Protocol:
    return Protocol.model_validate(
        {
            "name": "p",
            "version": "1",
            "policies": {"baseline": "pi0", "compare": ["evo0"]},
            "tasks": [{"id": t, "title": t, "instruction": t, "trials": 15} for t in "abcd"]
            + [
                {
                    "id": "s",
                    "title": "S",
                    "instruction": "s",
                    "trials": 15,
                    "score": {"kind": "stages", "stages": ["pick", "place"]},
                }
            ],
        }
    )


def test_plan_power_gives_the_family_level_beside_the_unadjusted() -> None:
    p = _five_cells()
    assert family_size(p) == 6  # four cells, and a staged cell compared stage by stage
    rows = [r for r in plan_power(p, 0.3, effect=0.4) if r.scope == "cell"]
    for r in rows:
        assert r.alpha == 0.05 and r.alpha_family == 0.05 / 6
        assert r.p2_up == mde(0.3, 15, 0.8, 0.05).p2_up
        assert r.p2_up_family == mde(0.3, 15, 0.8, 0.05 / 6).p2_up > r.p2_up
        assert r.power_at_effect_family < r.power_at_effect
        assert "Holm over the 6 planned comparisons" in r.family
    primary = next(r for r in plan_power(p, 0.3) if r.scope == "primary")
    assert primary.alpha_family is None  # one compared policy: the pooled test stands alone


def test_plan_power_cli_shows_both(tmp_path) -> None:
    path = tmp_path / "p.json"
    path.write_text(json.dumps(_five_cells().model_dump(mode="json")))
    res = cli("plan", str(path), "--power", "--format", "json")
    assert res.returncode == 0, res.stderr
    row = next(r for r in json.loads(res.stdout) if r["scope"] == "cell")
    assert row["alpha"] == 0.05 and row["alpha_family"] == 0.05 / 6
    text = cli("plan", str(path), "--power").stdout
    assert "Holm 0.00833" in text


def test_could_detect_sentence_uses_the_holm_level() -> None:
    """Two cells, one compared policy: a family of two, so the sentence's MDE is at 0.025."""
    r = report_of(
        proto(trials=15),
        {
            ("a", "pi0"): (5, 15),
            ("a", "evo0"): (6, 15),
            ("b", "pi0"): (5, 15),
            ("b", "evo0"): (5, 15),
        },
    )
    from evo0_eval.report.wording import comparison_sentence
    from evo0_eval.report.wording import family_size as report_family

    info = r.tables[0]
    assert report_family(r, info) == 2
    c = next(c for c in r.comparisons if c.task == "a")
    _, text = comparison_sentence(info, c, 0.05, report_family(r, info))
    at_holm = mde(5 / 15, 15, 0.8, 0.025).p2_up
    assert f"a rise to {at_holm:.0%}" in text and "alpha 0.05/2" in text, text
    assert f"{mde(5 / 15, 15, 0.8, 0.05).p2_up:.0%}" != f"{at_holm:.0%}"
    pooled = next(s.text for s in r.summary if s.scope.startswith("primary"))
    assert "could detect" in pooled and "Holm's first step" not in pooled  # one pooled test


def test_obrien_fleming_spending_convention_is_named() -> None:
    """The method text (the report's stopping note) says the spending is of the two-sided
    alpha, with the boundaries it gives, unlike gsDesign/rpact's alpha/2 per side."""
    from evo0_eval.stats.sequential import gs_boundaries, gs_method

    text = gs_method("obrien-fleming", 2)
    assert "two-sided alpha" in text and "gsDesign/rpact's alpha/2 per side" in text
    first, last = gs_boundaries((0.5, 1.0), 0.05, "obrien-fleming")
    assert f"{first:.3f}, {last:.3f}" in text
    assert "gsDesign" not in gs_method("pocock", 2)
