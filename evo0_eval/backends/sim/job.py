"""What a sim campaign run is, fixed once in the parent and sent to every worker unchanged.

A `SimJob` is plain, frozen, picklable data: the campaign's pinned protocol JSON (what the
campaign was created with, not whatever the file says today), its seed, one URI per policy,
the typed command-line policy options and the video settings. Workers rebuild the protocol
from the JSON once per process; nothing is re-resolved per trial.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from evo0_eval.episodes import RecordSettings
from evo0_eval.errors import UserError

VIDEO_MODES = ("none", "failures", "all")


@dataclass(frozen=True)
class PolicyOptions:
    """Command-line options for `torch:` policies (never from a protocol file, so a protocol
    never decides which code is imported); remote clients carry theirs in the URI fragment."""

    factory: str | None = None
    device: str | None = None
    replan_steps: int | None = None

    @classmethod
    def of(cls, options: dict | PolicyOptions | None) -> PolicyOptions:
        if isinstance(options, PolicyOptions):
            return options
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options or {}) - known)
        if unknown:
            raise UserError(
                f"unknown policy option {unknown[0]!r}; known: {', '.join(sorted(known))}"
            )
        return cls(**(options or {}))

    def for_uri(self, uri: str) -> dict:
        """The options that apply to this URI's scheme (see `registry.options_for`)."""
        from evo0_eval.policies.registry import options_for

        return options_for(uri, asdict(self))


@dataclass(frozen=True)
class VideoSettings:
    mode: str = "none"  # none | failures | all
    directory: str = "reports/videos"

    def __post_init__(self):
        if self.mode not in VIDEO_MODES:
            raise UserError(f"--video must be one of {', '.join(VIDEO_MODES)}, not {self.mode!r}")


@dataclass(frozen=True)
class SimJob:
    campaign_id: int
    protocol_json: str
    seed: int
    bindings: tuple[tuple[str, str], ...]  # (policy id, URI), in the protocol's policy order
    policy_options: PolicyOptions = field(default_factory=PolicyOptions)
    video: VideoSettings = field(default_factory=VideoSettings)
    record: RecordSettings | None = None  # episodes kept (evo0_eval.episodes), or none

    @property
    def binding_map(self) -> dict[str, str]:
        return dict(self.bindings)

    @classmethod
    def for_campaign(
        cls,
        campaign,
        bindings: dict[str, str],
        policy_options=None,
        video: str = "none",
        video_dir: Path | str = "reports/videos",
        record: RecordSettings | None = None,
    ) -> SimJob:
        """The job of a stored campaign; `bindings` already resolved (see `resolve_bindings`)."""
        return cls(
            campaign_id=campaign.id,
            protocol_json=campaign.protocol_json,
            seed=campaign.seed,
            bindings=tuple(bindings.items()),
            policy_options=PolicyOptions.of(policy_options),
            video=VideoSettings(video, str(video_dir)),
            record=record,
        )

    def protocol(self):
        """The pinned protocol, parsed (callers keep it: this parses every time)."""
        from evo0_eval.protocol.loader import protocol_from_json

        return protocol_from_json(self.protocol_json)
