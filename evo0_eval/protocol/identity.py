"""The protocol's `identity:` block: whether a policy server may change who it is mid-campaign.

The router and the remote client fingerprint each policy server's metadata before trial 1
and at every reconnect (docs/identity-and-metrics.md). A fingerprint that differs from the
campaign's first for that policy means another checkpoint or config now answers under the
same name, and the run stops with one line naming the binding. A lab that redeploys a server
between sessions on purpose (the same checkpoint behind a new config key, say) declares it
here, before the data, like the rest of the protocol:

    identity: {allow_change: true}        # every policy
    identity: {allow_change: [pi0]}       # these policies only

Either way each change is still recorded as an `identity` event.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, StrictBool, field_validator

from evo0_eval.ids import Ident
from evo0_eval.ids import first_duplicate as _first_duplicate


class Identity(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    allow_change: StrictBool | list[Ident] = Field(
        False,
        description="Policies whose server may change its metadata fingerprint mid-campaign "
        "(true: every policy); default false: a change stops the run",
    )

    @field_validator("allow_change", mode="before")
    @classmethod
    def _shape(cls, v: object) -> object:
        if not isinstance(v, bool | list):  # one line, not one per member of the union
            raise ValueError("must be true, false or a list of policy ids")
        return v

    @field_validator("allow_change")
    @classmethod
    def _unique(cls, v: bool | list[str]) -> bool | list[str]:
        if isinstance(v, list):
            if not v:
                raise ValueError("allow_change lists no policy (use false, or name policies)")
            dup = _first_duplicate(v)
            if dup:
                raise ValueError(f"policy {dup!r} is listed twice in allow_change")
        return v

    def allows(self, policy: str) -> bool:
        if isinstance(self.allow_change, bool):
            return self.allow_change
        return policy in self.allow_change


def allows_change(identity: Identity | None, policy: str) -> bool:
    """Whether `policy`'s server may change identity under this protocol (default: no)."""
    return identity is not None and identity.allows(policy)


def unknown_policies(identity: Identity | None, policies: list[str]) -> str:
    """'' or the problem with an `allow_change` list naming a policy the protocol lacks."""
    if identity is None or isinstance(identity.allow_change, bool):
        return ""
    from evo0_eval.suggest import did_you_mean

    for pid in identity.allow_change:
        if pid not in policies:
            return (
                f"identity.allow_change names unknown policy {pid!r}"
                f"{did_you_mean(pid, policies)}; the protocol's policies: {', '.join(policies)}"
            )
    return ""
