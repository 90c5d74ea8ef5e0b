"""The sim's side of episode recording: every `every`-th control step, the recorded cameras
are rendered at the policy's image size and handed, with the twin's state and the action
just taken, to `evo0_eval.episodes.EpisodeWriter` (which encodes them at once).

`Recorders` lets the control loop feed the trial's MP4 preview (`render.VideoRecorder`) and
its episode through one `maybe_add` call, so `episode.play` stays one loop for both.
"""

from __future__ import annotations

from pathlib import Path

from evo0_eval.episodes import EpisodeMeta, EpisodeWriter, RecordSettings, episode_dir
from evo0_eval.errors import UserError


class SimEpisodeRecorder:
    def __init__(self, env, settings: RecordSettings, control_hz: float, meta: EpisodeMeta):
        every = control_hz / settings.fps
        if every < 1 or abs(every - round(every)) > 1e-9:
            raise UserError(
                f"record fps {settings.fps} does not divide the sim's control rate "
                f"({control_hz:g} Hz)",
                location="record.fps",
            )
        self.env, self.every = env, round(every)
        self._seen: tuple | None = None
        self.size = tuple(env.settings.image_size)
        self.writer = EpisodeWriter(
            episode_dir(settings.directory, meta.campaign, meta.seq, meta.code),
            settings.cameras,
            settings.fps,
            meta,
        )

    def before(self, step: int, data) -> None:
        """What the policy saw at this step (a row pairs it with the action taken from it)."""
        self._seen = None
        if step % self.every == 0:
            images = self.env.cameras.render(data, self.size, self.writer.cameras)
            self._seen = (images, self.env.state())

    def maybe_add(self, step: int, data, action=None) -> None:
        if self._seen is None:
            return
        images, state = self._seen
        self._seen = None
        self.writer.add(step // self.every / self.writer.fps, images, state, action)

    def keep(self) -> Path | None:
        return self.writer.keep()

    def discard(self) -> None:
        self.writer.discard()


class Recorders:
    """The trial's video preview and episode (either may be None) behind one call."""

    def __init__(self, video, episode: SimEpisodeRecorder | None):
        self.video, self.episode = video, episode

    def __bool__(self) -> bool:
        return self.video is not None or self.episode is not None

    def before(self, step: int, data) -> None:
        if self.episode is not None:
            self.episode.before(step, data)

    def maybe_add(self, step: int, data, action=None) -> None:
        if self.video is not None:
            self.video.maybe_add(step, data)
        if self.episode is not None:
            self.episode.maybe_add(step, data, action)
