"""Policies behind one tiny interface (`base.Policy`); backends look them up by URI.

Only the interface and registry load here: scripted doubles, remote clients and torch
policies are imported lazily by `registry.make_policy`, so `evo0-eval --help` stays instant.
"""

from evo0_eval.policies.base import Observation, Policy, PolicyError, check_action

__all__ = ["Observation", "Policy", "PolicyError", "check_action"]
