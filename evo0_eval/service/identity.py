"""Whether the server behind each policy is still the one the campaign started with.

The router (`router.identity`) and the sim runner hand every metadata fingerprint they read
(`policies.identity`: before trial 1 and at every reconnect) to one `IdentityLedger` per
campaign. It records each as an `identity` event and compares it with the campaign's first
fingerprint for that policy: a different one means another checkpoint or config now answers
under the policy's name, which would mix two policies in one arm. Unless the pinned protocol
allows it (`identity: {allow_change: ...}`, declared before the data), that is
`IdentityChanged`, one line naming the binding, and the face stops. The comparison is with
the first fingerprint, not the last, so a refused change stays refused when the run is
resumed against the same changed server.
"""

from __future__ import annotations

import threading

from evo0_eval.errors import UserError
from evo0_eval.policies.identity import ServerIdentity
from evo0_eval.protocol.identity import allows_change
from evo0_eval.store.reads.identities import IdentitySeen, first_identities
from evo0_eval.store.writes.identities import record_identity


class IdentityChanged(UserError):
    """A policy's server changed its metadata fingerprint and the protocol does not allow
    it: the router stops routing, the sim run stops (nothing of the trial is stored)."""


def endpoint(binding: str) -> str:
    """The binding as named in the stop line: its URI without the #client-options."""
    return binding.partition("#")[0]


class IdentityLedger:
    """Thread-safe (the router's robot connections share one): each `observe` is one
    committed event through its own session."""

    def __init__(self, store, campaign_id: int, protocol, face: str):
        self.store, self.campaign_id, self.face = store, campaign_id, face
        self.identity_rule = getattr(protocol, "identity", None)
        self._lock = threading.Lock()
        with store.session() as s:
            self._first: dict[str, IdentitySeen | ServerIdentity] = dict(
                first_identities(s, campaign_id)
            )

    def observe(self, policy: str, binding: str, seen: ServerIdentity) -> None:
        """Record one fingerprint of `policy`'s server; IdentityChanged if it differs from
        the campaign's first and the protocol does not allow that."""
        allowed = allows_change(self.identity_rule, policy)
        with self._lock:
            first = self._first.setdefault(policy, seen)
            changed = first.fingerprint != seen.fingerprint
            payload = {
                "policy": policy,
                "binding": binding,
                **seen.to_dict(),
                "changed": changed,
                "allowed": allowed,
            }
            if changed:
                payload["first"] = first.fingerprint
            with self.store.session() as s:
                record_identity(s, self.campaign_id, self.face, payload)
        if changed and not allowed:
            raise IdentityChanged(
                f"the server bound to {policy} ({endpoint(binding)}) is not the one this "
                "campaign started with (its metadata fingerprint changed); stopped: "
                "restore that server, or run a new campaign whose protocol "
                f"allows it (identity: {{allow_change: [{policy}]}})",
                location=f"policy {policy}",
            )
