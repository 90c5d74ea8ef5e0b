"""The failure tags a sim run records by itself, part of every sim protocol's taxonomy.

A sim trial is tagged from the scene's own checks (`backends/sim/scenes/base.py`), not by a
person choosing from the protocol's `failure_tags`, so a sim run stores these whether or not
the protocol lists them. Kept here, below both the sim backend and `import`, so that the run
that records them and the import that reads them back accept the same set.
"""

from __future__ import annotations

from evo0_eval.protocol.schema import Protocol

SIM_TAGS = ("not_grasped", "wrong_object", "dropped", "off_target", "timeout")


def is_sim(protocol: Protocol) -> bool:
    """Whether the protocol has sim blocks (the sim backend needs one per task)."""
    return protocol.sim is not None or any(t.sim for t in protocol.tasks)


def recordable_tags(protocol: Protocol) -> list[str]:
    """The protocol's failure tags, and for a sim protocol the sim's own (`SIM_TAGS`)."""
    tags = list(protocol.failure_tags)
    if is_sim(protocol):
        tags += [t for t in SIM_TAGS if t not in tags]
    return tags
