"""The protocol's `record:` block: validated in one line per problem, shown by `schema`,
absent from the canonical JSON (and so the hash) while unset."""

from __future__ import annotations

import json

from tests.conftest import cli
from tests.episodes.conftest import write


def test_bad_record_block_is_one_line_each_with_its_location(tmp_path):
    path = write(tmp_path, "record: {episodes: true, cameras: [base, base], fps: 0, size: 3}\n")
    r = cli("validate", str(path))
    assert r.returncode == 1 and "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert all(line.startswith(f"{path}:") for line in lines), lines
    text = r.stderr
    assert "camera 'base' is listed twice" in text
    assert "record.fps" in text and "record" in text and "size" in text


def test_sim_checks_record_cameras_and_fps_against_the_scene(tmp_path):
    path = write(tmp_path, "record: {cameras: [base, wirst], fps: 3}\n")
    r = cli("validate", str(path))
    assert r.returncode == 1
    assert "the sim has no camera 'wirst' (did you mean 'wrist'?)" in r.stderr
    assert "fps 3 does not divide the sim's control rate (20 Hz)" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 2


def test_schema_shows_the_record_block():
    r = cli("schema")
    doc = json.loads(r.stdout)
    assert "record" in doc["properties"]
    rec = doc["$defs"]["Record"]
    assert set(rec["properties"]) == {"episodes", "cameras", "fps"}


def test_unset_record_leaves_the_canonical_json_unchanged(tmp_path):
    from evo0_eval.protocol.loader import canonical_json, load_protocol

    plain = canonical_json(load_protocol(write(tmp_path)).protocol)
    assert '"record"' not in plain
    rec = load_protocol(write(tmp_path, "record: {cameras: [base]}\n", "r.yaml")).protocol
    assert json.loads(canonical_json(rec))["record"] == {
        "episodes": True,
        "cameras": ["base"],
        "fps": 10,
    }
