"""Policies before trial 1: which URI each protocol policy is bound to (command line, then
the sim block, then sweep variants) and each policy built, connected and asked for one
`act()` up front, so a bad binding is one line before anything is written. The live
instances are handed to the serial runner instead of being built twice."""

from __future__ import annotations

import sys

from evo0_eval.backends.sim.episode import SimWorker, TrialSpec
from evo0_eval.backends.sim.job import PolicyOptions
from evo0_eval.errors import UserError


class ProbedPolicies(dict):
    """`probe_policies`' answer: policy id -> is a test double, plus the live `instances` it
    built, so a serial run plays with them instead of building each policy a second time.
    Whoever runs the campaign closes them (`close()`); a run that never starts may too."""

    def __init__(self, instances: dict, bindings: dict[str, str]):
        super().__init__({pid: p.is_test_double for pid, p in instances.items()})
        self.instances, self.bindings = instances, dict(bindings)

    def take(self, bindings: dict[str, str] | None = None) -> dict:
        """Hand the instances over (once): the caller now owns and closes them. Instances
        probed for other bindings than `bindings` are closed instead of handed over."""
        taken, self.instances = self.instances, {}
        if bindings is not None and bindings != self.bindings:
            close_all(taken)
            return {}
        return taken

    def close(self) -> None:
        for policy in self.take().values():
            policy.close()


def resolve_bindings(protocol, cli: dict[str, str]) -> dict[str, str]:
    """policy id -> URI for every protocol policy: command line first, then the sim block.
    The one check of unknown policy ids on the command line (`validate` checks the file's)."""
    from evo0_eval.protocol.sweeps import bind_variants
    from evo0_eval.suggest import did_you_mean

    ids = protocol.policies.all
    swept = [s.policy for s in protocol.sweeps]
    for pid in cli:
        if pid not in ids and pid not in swept:
            raise UserError(
                f"unknown policy {pid!r}{did_you_mean(pid, ids)}; protocol policies: "
                f"{', '.join(ids)}",
                location=f"--policy {pid}",
            )
    merged = {**((protocol.sim or {}).get("policies") or {}), **cli}
    try:  # a sweep's variants derive their URIs from the swept policy's binding
        merged = bind_variants(protocol, merged)
    except ValueError as exc:
        raise UserError(str(exc), location="--policy") from None
    missing = [p for p in ids if not merged.get(p)]
    if missing:
        raise UserError(
            f"no sim binding for policy {missing[0]!r}: pass --policy "
            f"{missing[0]}=URI (e.g. scripted:oracle) or add it under sim: policies:",
            location="--policy",
        )
    return {p: merged[p] for p in ids}


def probe_policies(
    binds: dict[str, str], options: dict, protocol=None, seed: int | None = None
) -> dict[str, bool]:
    """Build (and, for servers, connect to) each policy once up front, so a bad URI, a bad
    checkpoint or a missing API key fails before trial 1. Given the `protocol`, each policy
    must also answer one `act()` on a real first observation (`preflight`): a refused
    connection, a wrong action size or NaN is one UserError before anything is written.
    The answer (policy id -> test double) keeps the built policies for `run_sim_campaign`."""
    probed = probe(binds, PolicyOptions.of(options))
    if protocol is not None:
        try:
            preflight(protocol, probed, seed)
        except BaseException:
            probed.close()
            raise
    return probed


def preflight(protocol, probed: ProbedPolicies, seed: int | None = None) -> None:
    """One `act()` per policy on the first cell's first layout, with the instances probed."""
    from evo0_eval.backends.sim.episode import PolicyCrash
    from evo0_eval.policies.base import PolicyError

    cell = protocol.cells()[0]
    worker = SimWorker(
        protocol,
        protocol.seed if seed is None else seed,
        probed.bindings,
        policies=probed.instances,
    )
    try:
        for pid, uri in probed.bindings.items():
            spec = TrialSpec(0, 0, "", *cell.key, 0, pid)  # type: ignore[call-arg]  # key: 3 fields
            try:
                worker.first_action(spec)
            except (PolicyError, PolicyCrash) as exc:
                raise UserError(
                    f"policy {pid} ({uri}) failed its first act() before trial 1: {exc}",
                    location=f"policy {pid}",
                ) from None
    finally:
        worker.release_envs()


def probe(binds: dict[str, str], options: PolicyOptions) -> ProbedPolicies:
    from evo0_eval.policies.base import PolicyError
    from evo0_eval.policies.registry import make_policy

    built: dict = {}
    try:
        for pid, uri in binds.items():
            built[pid] = policy = make_policy(uri, **options.for_uri(uri))
            try:
                if hasattr(policy, "check"):
                    policy.check()
            except PolicyError as exc:
                sys.stderr.write(f"warning: policy {pid} ({uri}): {exc}\n")
    except BaseException:
        close_all(built)
        raise
    return ProbedPolicies(built, binds)


def close_all(policies: dict) -> None:
    for policy in policies.values():
        policy.close()
