"""The router's side of episode recording: every routed call's observation (the robot's
request frame) and the actions the robot got back are kept as the running trial's episode
(`evo0_eval.episodes.EpisodeWriter`).

The robot's loop must not wait for it: `observe()` only queues the two frames as they are
(bytes, nothing decoded), and one worker thread decodes, encodes the camera images and
writes; a trial's episode is kept when the router moves on to another trial or shuts down.
A full queue drops the call's row (counted, said once) rather than slow the robot down.

An openpi observation names its images by key (`observation/exterior_image_1_left`): a
recorded camera is matched by the key or its last `/` part. The state is every other
numeric array of the observation, flattened in key order (e.g. joint and gripper positions);
the action row is the first action of the chunk the robot received (the one it runs now).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from evo0_eval.episodes import EpisodeMeta, EpisodeWriter, RecordSettings, episode_dir
from evo0_eval.policies import wire

QUEUE_CALLS = 256  # calls held for the worker (a few seconds of a 50 Hz loop)


def split_observation(obs: dict, cameras) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """(images by recorded camera, state vector) of one openpi observation."""
    images: dict[str, np.ndarray] = {}
    state: list[np.ndarray] = []
    for key in sorted(obs):
        value = obs[key]
        if not isinstance(value, np.ndarray) or value.dtype.kind not in "uif":
            continue
        name = key.rsplit("/", 1)[-1]
        cam = key if key in cameras else name if name in cameras else None
        if cam is not None:
            images[cam] = value
        elif value.ndim <= 1:
            state.append(value.astype(np.float32).ravel())
    return images, np.concatenate(state) if state else np.zeros(1, np.float32)


def first_action(reply: Any) -> np.ndarray | None:
    actions = reply.get("actions") if isinstance(reply, dict) else None
    if actions is None:
        return None
    a = np.asarray(actions, dtype=np.float32)
    return a[0] if a.ndim >= 2 else a.ravel()


class RouterRecorder:
    """One per router. `identify(trial_id)` gives the trial's `EpisodeMeta` (read from the
    store in the worker's own session, so the routing sessions never wait on it)."""

    def __init__(
        self,
        settings: RecordSettings,
        identify: Callable[[int], EpisodeMeta],
        say: Callable[[str], None] = lambda text: None,
    ):
        self.settings, self.identify, self.say = settings, identify, say
        self.dropped = 0
        self.kept: list[str] = []
        self._queue: queue.Queue = queue.Queue(maxsize=QUEUE_CALLS)
        self._writer: EpisodeWriter | None = None
        self._trial: int | None = None
        self._thread = threading.Thread(target=self._run, daemon=True, name="evo0-recorder")
        self._thread.start()

    def observe(self, trial_id: int, frame: bytes, reply: bytes | str) -> None:
        """On the routing thread: queue the call, never block it."""
        if not isinstance(reply, bytes):
            return  # an error text: no action reached the robot
        try:
            self._queue.put_nowait((trial_id, frame, reply))
        except queue.Full:
            self.dropped += 1
            if self.dropped == 1:
                self.say("recording falls behind: calls are dropped from the episode")

    def close(self) -> None:
        """Finish the queued calls and keep the last trial's episode."""
        self._queue.put(None)
        self._thread.join()

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                self._finish()
                return
            try:
                self._add(*item)
            except Exception as exc:  # noqa: BLE001 - a bad frame must not kill the worker
                self.say(f"recording trial {item[0]}: {type(exc).__name__}: {exc}"[:300])

    def _add(self, trial_id: int, frame: bytes, reply: bytes) -> None:
        if trial_id != self._trial:
            self._finish()
            meta = self.identify(trial_id)
            folder = episode_dir(self.settings.directory, meta.campaign, meta.seq, meta.code)
            self._writer = EpisodeWriter(folder, self.settings.cameras, self.settings.fps, meta)
            self._trial = trial_id
        action = first_action(wire.unpackb(reply))
        if action is None or self._writer is None:
            return
        images, state = split_observation(wire.unpackb(frame), self.settings.cameras)
        self._writer.add(self._writer.frames / self._writer.fps, images, state, action)

    def _finish(self) -> None:
        if self._writer is not None:
            kept = self._writer.keep()
            if kept is not None:
                self.kept.append(str(kept))
                self.say(f"trial {self._trial}: episode kept in {kept}")
        self._writer, self._trial = None, None


def trial_identity(store, campaign_id: int) -> Callable[[int], EpisodeMeta]:
    """`identify` for a campaign: the trial's cell, initial condition, code and instruction;
    the policy only where the campaign is revealed (blinding.is_revealed, asked each time)."""

    def identify(trial_id: int) -> EpisodeMeta:
        from evo0_eval.blinding import is_revealed
        from evo0_eval.protocol.schema import CellKey
        from evo0_eval.store.writes import repo

        with store.session() as s:
            t = repo.get_trial(s, trial_id)
            camp = repo.get_campaign(s, campaign_id)
            protocol = repo.campaign_protocol(camp)
            cell = protocol.cell(CellKey.of(t))
            revealed = is_revealed(s, camp, protocol)
            return EpisodeMeta(
                campaign=campaign_id,
                trial=t.id,
                seq=t.seq,
                code=t.code,
                task=t.task,
                condition=t.condition,
                level=t.level,
                initial=t.initial_index,
                instruction=getattr(cell, "instruction", cell.task.instruction),
                source="router",
                policy=t.policy if revealed else None,
            )

    return identify
