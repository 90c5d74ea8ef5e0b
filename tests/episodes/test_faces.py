"""The console's trial view carries the trial's kept video (episode or sim video) once the
campaign is revealed, never while it is hidden (an executor's path may name the policy)."""

from __future__ import annotations

from types import SimpleNamespace

from tests.conftest import import_or_need

import_or_need("jinja2", "the web extra is not installed (pip install -e '.[web]')")


def _row(**kw):
    base = dict(
        id=4, campaign_id=1, seq=3, code="K9L7", task="centering", condition=None, level=None,
        initial="1", pair=0, status="done", invalid_reason=None, policy="pi0",
        artifact="reports/episodes/c1/t0003_K9L7/base.mp4",
    )  # fmt: skip
    return SimpleNamespace(**{**base, **kw})


def test_trial_view_shows_the_video_only_when_revealed(tmp_path):
    from evo0_eval.protocol.loader import load_protocol
    from evo0_eval.service.views import TrialView
    from evo0_eval.web import model
    from tests.episodes.conftest import write

    protocol = load_protocol(write(tmp_path)).protocol
    shown = model.trial_view(protocol, TrialView.of(_row(), revealed=True))
    assert shown["video"] == "reports/episodes/c1/t0003_K9L7/base.mp4"
    hidden = model.trial_view(protocol, TrialView.of(_row(), revealed=False))
    assert hidden["video"] is None
    none = model.trial_view(protocol, TrialView.of(_row(artifact=None), revealed=True))
    assert none["video"] is None


def test_trial_page_template_renders_the_video_path():
    from evo0_eval.web.pages import TEMPLATES

    html = TEMPLATES.get_template("trial.html").render(
        t={
            "trial": 4, "code": "K9L7", "progress": {"done": 0, "valid": 1, "invalid": 0,
            "cell_done": 0, "cell_valid": 1}, "task_title": "c", "instruction": "i",
            "setup": "s", "initial": "1", "score": {"kind": "binary"}, "failure_tags": [],
            "video": "reports/episodes/c1/t0003_K9L7/base.mp4",
        },
        values={}, csrf="x", key="k", campaign=1, request=None,
    )  # fmt: skip
    assert '<dd id="video"><code>reports/episodes/c1/t0003_K9L7/base.mp4</code></dd>' in html
