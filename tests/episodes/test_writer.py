"""EpisodeWriter: frames encoded as they arrive, rows read back, nothing left on discard."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import import_or_need

av = import_or_need("av", "PyAV is the dataset extra's (pip install -e '.[dataset]')")


def _meta(policy=None):
    from evo0_eval.episodes import EpisodeMeta

    return EpisodeMeta(1, 7, 3, "K9L7", "centering", None, None, 2, "do it", "sim", policy)


def _frames(i):
    base = np.full((32, 48, 3), (i * 8) % 256, np.uint8)
    return {"base": base, "wrist": 255 - base}


def test_frames_are_encoded_while_recording_and_read_back(tmp_path):
    from evo0_eval.episodes import EpisodeWriter, read_episode

    w = EpisodeWriter(tmp_path / "ep", ["base", "wrist"], 10, _meta())
    for i in range(12):
        w.add(i / 10, _frames(i), np.arange(5) + i, np.arange(4) * i)
        if i == 5:  # encoded so far: the video file grows during the trial
            assert (tmp_path / "ep.part" / "base.mp4").exists()
    folder = w.keep()
    assert folder == tmp_path / "ep" and not (tmp_path / "ep.part").exists()
    ep = read_episode(folder)
    assert ep is not None and ep.state.shape == (12, 5) and ep.action.shape == (12, 4)
    assert ep.action[3].tolist() == [0, 3, 6, 9]
    assert "policy" not in ep.meta  # a blinded run's file never names it
    assert ep.meta["trial"] == 7 and ep.meta["code"] == "K9L7" and ep.meta["initial"] == 2
    with av.open(str(ep.video("wrist"))) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) == 12 and frames[0].shape == (32, 48, 3)
    assert abs(int(frames[4].mean()) - (255 - 32)) <= 3  # the wrist's own frame, in order


def test_unblinded_meta_names_the_policy_and_discard_leaves_nothing(tmp_path):
    from evo0_eval.episodes import EpisodeWriter, read_episode

    w = EpisodeWriter(tmp_path / "ep", ["base"], 5, _meta("pi0"))
    w.add(0.0, _frames(0), [0.0], [1.0])
    assert read_episode(w.keep()).meta["policy"] == "pi0"
    gone = EpisodeWriter(tmp_path / "void", ["base"], 5, _meta())
    gone.add(0.0, _frames(0), [0.0], [1.0])
    gone.discard()
    assert not (tmp_path / "void").exists() and not (tmp_path / "void.part").exists()


def test_a_missing_camera_or_odd_size_is_one_clear_error(tmp_path):
    from evo0_eval.episodes import EpisodeWriter
    from evo0_eval.errors import UserError

    w = EpisodeWriter(tmp_path / "ep", ["base", "side"], 5, _meta())
    with pytest.raises(UserError, match="no image 'side' to record"):
        w.add(0.0, _frames(0), [0.0], [1.0])
    w.discard()
    odd = EpisodeWriter(tmp_path / "odd", ["base"], 5, _meta())
    with pytest.raises(UserError, match="even height and width"):
        odd.add(0.0, {"base": np.zeros((31, 48, 3), np.uint8)}, [0.0], [1.0])
    odd.discard()
