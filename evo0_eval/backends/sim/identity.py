"""The sim run's side of policy-server identity (service.identity decides).

A remote policy fingerprints the server's metadata at each connect
(`RemotePolicy.server_identities`, cleared by each trial's reset). The probe before trial 1 connected the parent's instances,
so their fingerprints are recorded first; pool and cluster workers build their own, and
each trial's result carries the connects made during it (`TrialResult.identities`). The
parent records them before it stores the trial: a refused change stops the run with the
ledger's one line and leaves that trial pending (it was played, at least in part, by a
server the campaign did not start with).
"""

from __future__ import annotations

from collections.abc import Iterator

from evo0_eval.policies.identity import ServerIdentity
from evo0_eval.service.identity import IdentityChanged, IdentityLedger


def screened(
    results, ledger: IdentityLedger, live: dict, bindings: dict[str, str], specs, summary
) -> Iterator:
    """`results` with each trial's fingerprints recorded first; stops (and sets
    `summary.stopped_reason`) at the first refused change."""
    policy_of = {t.trial_id: t.policy for t in specs}
    try:
        try:
            for pid, policy in live.items():
                seen = getattr(policy, "identity", None)
                if isinstance(seen, ServerIdentity):  # a policy's own `identity` is not one
                    ledger.observe(pid, bindings[pid], seen)
            for result in results:
                for seen in result.identities:
                    if isinstance(seen, ServerIdentity):
                        ledger.observe(policy_of[result.trial_id], result.binding, seen)
                yield result
        except IdentityChanged as exc:
            summary.stopped_reason = exc.message
    finally:
        if hasattr(results, "close"):
            results.close()  # a pool drops what is in flight (pending), as _store_all does
