"""The sim runner as a campaign Backend (see evo0_eval/campaign.py): plays the pending trials
in MuJoCo with the campaign's pinned protocol, every write under the campaign's lease."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from evo0_eval.campaign import Campaign, RunResult
    from evo0_eval.store.leases.locks import Lease
    from evo0_eval.store.schema.db import Store


@dataclass
class SimBackend:
    """`bindings` (policy id -> URI) win over the protocol's `sim: policies:`;
    `policy_options` go to `torch:` policies; `probed` is `probe_policies`' answer when the
    caller already built each policy once (the CLI does, before writing a campaign)."""

    bindings: dict[str, str] = field(default_factory=dict)
    workers: int = 1
    cluster: str | None = None  # Dask: local, local:N or tcp://HOST:PORT
    video: str = "none"
    video_dir: Path = Path("reports/videos")
    console: object | None = None
    policy_options: dict | None = None
    probed: dict[str, bool] | None = None
    max_consecutive_invalid: int = 3
    record: bool = False  # `run --record`: keep every trial's episode (also protocol record:)
    record_dir: Path = Path("reports/episodes")
    name: str = field(default="sim", init=False)
    operator: str = field(default="sim", init=False)

    def run(self, store: Store, campaign: Campaign, lease: Lease) -> RunResult:
        from evo0_eval.backends.sim.runner import run_sim_campaign
        from evo0_eval.campaign import RunResult

        summary = run_sim_campaign(
            store,
            campaign.id,
            campaign.protocol,
            bindings=self.bindings,
            workers=self.workers,
            video=self.video,
            video_dir=self.video_dir,
            console=self.console,
            policy_options=self.policy_options,
            probed=self.probed,
            lease=lease,
            max_consecutive_invalid=self.max_consecutive_invalid,
            cluster=self.cluster,
            record=self.record,
            record_dir=self.record_dir,
        )
        status = (
            "interrupted"
            if summary.interrupted
            else "finished"
            if not summary.remaining
            else "stopped"
        )
        return RunResult(
            campaign.id, status, summary.done, summary.invalid, summary.remaining, detail=summary
        )
