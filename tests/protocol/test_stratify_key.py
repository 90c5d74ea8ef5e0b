"""`analysis.stratify` (added after campaigns were pinned) leaves canonical JSON unchanged
while unset, so existing protocols with an `analysis:` block keep their sha256."""

from evo0_eval.protocol import load_protocol
from tests.conftest import write

BASE = """\
name: s
version: 1
policies: {baseline: pi0, compare: [evo0]}
analysis: {alpha: 0.01}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 2}
"""


def test_unset_stratify_is_not_in_the_canonical_json(tmp_path):
    plain = load_protocol(write(tmp_path / "a.yaml", BASE))
    assert "stratify" not in plain.canonical_json and '"alpha":0.01' in plain.canonical_json
    asked = load_protocol(
        write(
            tmp_path / "b.yaml", BASE.replace("{alpha: 0.01}", "{alpha: 0.01, stratify: station}")
        )
    )
    assert '"stratify":"station"' in asked.canonical_json
    assert asked.sha256 != plain.sha256 and asked.protocol.analysis.stratify == "station"
