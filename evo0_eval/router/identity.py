"""The router's side of policy-server identity (service.identity decides, this wires it in).

- Before trial 1: `RouterIdentity.preflight` connects to every bound server once, so each
  one's metadata fingerprint is recorded (and compared with what the campaign saw in an
  earlier router session) before the robot's first call. A server that is not up yet is
  recorded when it first answers.
- At every (re)connect of an upstream: `attach` makes `Upstream` hand the new metadata's
  fingerprint to the campaign's `IdentityLedger`.
- On a refused change the upstream raises `RouteFault(upstream.CHANGED)`, whose words are the
  same whichever policy changed (the robot, the operator's screen and the trial's invalid
  reason see only those); the router records that fault for the running trial, prints the
  one line naming the binding on its own terminal, answers every later call with
  `STOPPED`, and shuts down (`evo0-eval route` then exits with that line).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping

from evo0_eval.policies.base import PolicyError
from evo0_eval.router.upstream import Upstream
from evo0_eval.service.identity import IdentityLedger
from evo0_eval.store.writes import lookups

STOPPED = (
    "the router stopped: a policy server is not the one this campaign started with; "
    "see the router's terminal"
)


class RouterIdentity:
    """One per router: the ledger, and the stop line once a change was refused."""

    def __init__(self, store, campaign_id: int, bindings: Mapping[str, str]):
        with store.session() as s:
            protocol = lookups.campaign_protocol(lookups.get_campaign(s, campaign_id))
        self.ledger = IdentityLedger(store, campaign_id, protocol, face="router")
        self.bindings = dict(bindings)
        self.stopped = ""
        self._shut = False
        self._lock = threading.Lock()

    def attach(self, upstream: Upstream, policy: str) -> Upstream:
        """Have `upstream` report each metadata frame it reads for `policy`."""
        binding = self.bindings[policy]
        upstream.on_identity = lambda seen: self.ledger.observe(policy, binding, seen)
        return upstream

    def preflight(self) -> list[str]:
        """Connect to each server once and record its fingerprint; the lines to print for
        servers not reachable yet. IdentityChanged (a UserError) if one changed."""
        lines = []
        for policy, uri in self.bindings.items():
            up = self.attach(Upstream.from_uri(uri), policy)
            try:
                up.check()
            except PolicyError as exc:
                lines.append(f"{policy}: {exc}; its identity is recorded when it first answers")
            finally:
                up.close()
        return lines

    def stop(self, line: str, say: Callable[[str], None]) -> None:
        """The first refused change: remember its line and print it; every later call is
        answered `STOPPED`, and `shut` follows once the robot has its error reply."""
        with self._lock:
            if self.stopped:
                return
            self.stopped = line
        say(line)

    def shut(self, shutdown: Callable[[], None]) -> None:
        """Shut the router down once, from a thread of its own (a connection handler
        cannot wait for itself to end)."""
        with self._lock:
            if self._shut:
                return
            self._shut = True
        threading.Thread(target=shutdown, daemon=True, name="evo0-router-stop").start()
