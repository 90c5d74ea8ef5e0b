"""Recorded episodes: each trial's camera frames, state, actions and timestamps, kept as the
trial runs (the sim backend and the router both write them through `EpisodeWriter`) and
exported as a LeRobot dataset afterwards (`evo0_eval.transfer.lerobot`).

An episode's folder never names the policy while the campaign is blinded: its metadata
holds the trial id, cell, initial condition and display code, and the policy only when
the campaign was revealed when the file was written (see `episode_meta`).
"""

from evo0_eval.episodes.layout import EpisodeFiles, episode_dir, episode_video, read_episode
from evo0_eval.episodes.settings import RecordSettings, record_settings
from evo0_eval.episodes.writer import EpisodeMeta, EpisodeWriter

__all__ = [
    "EpisodeFiles",
    "EpisodeMeta",
    "EpisodeWriter",
    "RecordSettings",
    "episode_dir",
    "episode_video",
    "read_episode",
    "record_settings",
]
