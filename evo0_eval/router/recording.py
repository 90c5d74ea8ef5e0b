"""The router's side of episode recording: every routed call's observation (the robot's
request frame) and the actions the robot got back are kept as the running trial's episode
(`evo0_eval.episodes.EpisodeWriter`).

The robot's loop must not wait for it: `observe()` only queues the two frames as they are
(bytes, nothing decoded), and an encoder process decodes, encodes the camera images and
writes (a thread would hold the interpreter lock the routing threads need while they
answer the robot); a trial's episode is kept when the router moves on to another trial or
shuts down. A full queue drops the call's row (counted, said once) rather than slow the
robot down.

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
    """One per router. `identify(trial_id)` gives the trial's `EpisodeMeta` (one store read
    when the router moves to a new trial). The decoding and encoding run in a child process
    of their own, so they never hold the routing threads' interpreter lock."""

    def __init__(
        self,
        settings: RecordSettings,
        identify: Callable[[int], EpisodeMeta],
        say: Callable[[str], None] = lambda text: None,
    ):
        import multiprocessing as mp

        self.settings, self.identify, self.say = settings, identify, say
        self.dropped = 0
        self.kept: list[str] = []
        ctx = mp.get_context("spawn")  # the router has threads: never fork it
        self._queue = ctx.Queue(maxsize=QUEUE_CALLS)
        self._done = ctx.Queue()
        self._proc = ctx.Process(
            target=encode_episodes, args=(self._queue, self._done, settings), daemon=True
        )
        self._proc.start()
        self._trial: int | None = None
        self._lock = threading.Lock()
        self._closed = False

    def observe(self, trial_id: int, frame: bytes, reply: bytes | str) -> None:
        """On the routing thread: queue the call as sent, never wait for the encoder."""
        if not isinstance(reply, bytes):
            return  # an error text: no action reached the robot
        with self._lock:
            if trial_id != self._trial:
                self._queue.put(("trial", self.identify(trial_id)))
                self._trial = trial_id
            try:
                self._queue.put_nowait(("row", frame, reply))
            except queue.Full:
                self.dropped += 1
                if self.dropped == 1:
                    self.say("recording falls behind: calls are dropped from the episode")

    def close(self) -> None:
        """Finish the queued calls and keep the last trial's episode."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._queue.put(None)
        kept, lines = self._done.get(timeout=600)
        self._proc.join(timeout=60)
        self.kept.extend(kept)
        for line in lines:
            self.say(line)


def encode_episodes(calls, done, settings: RecordSettings) -> None:
    """The encoder process: ("trial", meta) starts a trial's episode (keeping the one
    before), ("row", frame, reply) adds a call, None keeps the last and reports back."""
    import os

    try:
        os.nice(5)  # the robot's calls come first on a busy machine
    except OSError:
        pass
    writer: EpisodeWriter | None = None
    kept: list[str] = []
    lines: list[str] = []

    def finish() -> None:
        if writer is not None:
            folder = writer.keep()
            if folder is not None:
                kept.append(str(folder))
                lines.append(f"trial {writer.meta.trial}: episode kept in {folder}")

    while (item := calls.get()) is not None:
        try:
            if item[0] == "trial":
                finish()
                meta = item[1]
                folder = episode_dir(settings.directory, meta.campaign, meta.seq, meta.code)
                writer = EpisodeWriter(folder, settings.cameras, settings.fps, meta)
                continue
            action = first_action(wire.unpackb(item[2]))
            if action is None or writer is None:
                continue
            images, state = split_observation(wire.unpackb(item[1]), settings.cameras)
            writer.add(writer.frames / writer.fps, images, state, action)
        except Exception as exc:  # noqa: BLE001 - a bad frame must not end the recording
            lines.append(f"recording: {type(exc).__name__}: {exc}"[:300])
    finish()
    done.put((kept, lines))


def trial_identity(store, campaign_id: int) -> Callable[[int], EpisodeMeta]:
    """`identify` for a campaign: the trial's cell, initial condition, code and instruction;
    the policy only where the campaign is revealed (blinding.is_revealed, asked each time)."""

    def identify(trial_id: int) -> EpisodeMeta:
        from evo0_eval.blinding import is_revealed
        from evo0_eval.protocol.schema import CellKey
        from evo0_eval.store.writes import lookups

        with store.session() as s:
            t = lookups.get_trial(s, trial_id)
            camp = lookups.get_campaign(s, campaign_id)
            protocol = lookups.campaign_protocol(camp)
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
