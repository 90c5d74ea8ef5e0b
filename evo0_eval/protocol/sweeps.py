"""Parameter sweeps as protocol axes: one compared policy becomes one policy per value.

    sweeps:
      - policy: evo0
        parameter: replan_steps      # a policy option, bound into each variant's URI
        values: [15, 17, 20, 22, 25]
      - policy: pi0
        checkpoint: [torch:ckpt/15k.safetensors, torch:ckpt/25k.safetensors]

expands `evo0` into `evo0[replan_steps=15]`, ... in place in `policies.compare` (the baseline
stays fixed so each variant is also compared with it). The protocol file keeps the sweep as
written (its canonical JSON, hash and stored copy are of the source), the expansion is
recomputed on every validation, so a stored protocol reloads to the same policies.

Binding (`variant_uri`): a variant's URI is its base policy's URI with the parameter set —
a query parameter for `scripted:` doubles, a fragment option for `ws://`/`wss://` servers
(never sent to the server) and `learned:` models (`learned:vision-fused#replan_steps=15`)
— or, for checkpoint sweeps, the listed URI itself.
"""

from __future__ import annotations

from pathlib import PurePosixPath
from typing import Any
from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from evo0_eval.protocol.schemes import known_scheme

ID_MAX = 64  # trials.policy is String(64)
Value = int | float | str


class Sweep(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    policy: str = Field(description="A compared policy id; it is replaced by its variants")
    parameter: str | None = Field(None, pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    values: list[Value] | None = None
    checkpoint: list[str] | None = Field(None, description="Policy URIs, one variant each")
    labels: list[str] | None = Field(
        None, description="Variant labels (default: the values, or each checkpoint's file stem)"
    )

    @field_validator("values", "checkpoint", "labels")
    @classmethod
    def _non_empty_distinct(cls, v: list[Any] | None) -> list[Any] | None:
        if v is None:
            return v
        if not v:
            raise ValueError("a sweep needs at least one value")
        seen = set()
        for x in v:
            if isinstance(x, bool):
                raise ValueError(f"sweep value {x!r} must be a number or text")
            if str(x) in seen:
                raise ValueError(f"duplicate sweep value {x!r}")
            seen.add(str(x))
        return v

    @model_validator(mode="after")
    def _one_axis(self) -> Sweep:
        if self.checkpoint is not None:
            if self.parameter is not None or self.values is not None:
                raise ValueError("a sweep takes either checkpoint: [URIs] or parameter: + values:")
        elif self.parameter is None or self.values is None:
            raise ValueError("a sweep needs parameter: and values: (or checkpoint: [URIs])")
        if self.labels is not None and len(self.labels) != len(self.axis_values()):
            raise ValueError(
                f"labels has {len(self.labels)} entries but the sweep has "
                f"{len(self.axis_values())} values"
            )
        ids = self.variant_ids()
        if len(set(ids)) != len(ids):
            raise ValueError("two checkpoints have the same file stem; give the sweep labels:")
        for vid in ids:
            if len(vid) > ID_MAX:
                raise ValueError(f"variant id {vid!r} is longer than {ID_MAX} characters")
        return self

    @property
    def axis(self) -> str:
        return "checkpoint" if self.checkpoint is not None else str(self.parameter)

    def axis_values(self) -> list[Value]:
        return list(self.checkpoint if self.checkpoint is not None else self.values or [])

    def variant_labels(self) -> list[str]:
        if self.labels is not None:
            return list(self.labels)
        return [_label(v, self.checkpoint is not None) for v in self.axis_values()]

    def variant_ids(self) -> list[str]:
        return [f"{self.policy}[{self.axis}={label}]" for label in self.variant_labels()]


def _label(value: Value, is_checkpoint: bool) -> str:
    """Checkpoint URIs are labelled by their file stem (`torch:ckpt/15k.safetensors` → 15k)."""
    if not is_checkpoint:
        return str(value)
    text = str(value)
    path = urlsplit(text).path or text.partition(":")[2] or text
    return PurePosixPath(path).stem or text


def expand(base: list[str], sweeps: list[Sweep]) -> list[str]:
    """The compare list with each swept policy replaced in place by its variants; sweeps of
    unknown policies are left for `sweep_errors` to report with their location."""
    by_policy = {s.policy: s for s in sweeps}
    out: list[str] = []
    for pid in base:
        out.extend(by_policy[pid].variant_ids() if pid in by_policy else [pid])
    return out


def variants(sweeps: list[Sweep]) -> dict[str, tuple[Sweep, Value]]:
    """variant id -> (its sweep, its value)."""
    return {vid: (s, v) for s in sweeps for vid, v in zip(s.variant_ids(), s.axis_values())}


def sweep_errors(baseline: str, compare: list[str], sweeps: list[Sweep]) -> list[tuple[int, str]]:
    """(sweep index, message) for sweeps naming no compared policy or sweeping one twice."""
    errors, seen = [], set()
    for i, s in enumerate(sweeps):
        if s.policy == baseline:
            errors.append(
                (
                    i,
                    f"sweep of the baseline {s.policy!r}: sweep a compared policy "
                    "(the baseline is the fixed reference every variant is tested against)",
                )
            )
        elif s.policy not in compare:
            errors.append(
                (
                    i,
                    f"sweep names unknown policy {s.policy!r}; compared policies: "
                    f"{', '.join(compare)}",
                )
            )
        elif s.policy in seen:
            errors.append((i, f"policy {s.policy!r} is swept twice"))
        seen.add(s.policy)
    clash = set(compare) & set(variants(sweeps))
    if clash:
        errors.append((0, f"variant id {sorted(clash)[0]!r} is also a listed policy"))
    return errors


def variant_uri(base_uri: str | None, sweep: Sweep, value: Value) -> str:
    """The URI a variant is bound to; ValueError says why a base URI cannot carry the value."""
    if sweep.checkpoint is not None:
        return str(value)
    if not base_uri:
        raise ValueError(f"no binding for swept policy {sweep.policy!r}")
    parts = urlsplit(base_uri)
    scheme = parts.scheme.lower()
    known = known_scheme(base_uri)
    slot = known.sweep_slot if known is not None else None
    pair = (str(sweep.parameter), str(value))
    if slot == "query":
        query = [q for q in parse_qsl(parts.query, keep_blank_values=True) if q[0] != pair[0]]
        return urlunsplit(parts._replace(query=urlencode([*query, pair])))
    if slot == "fragment":
        frag = [q for q in parse_qsl(parts.fragment, keep_blank_values=True) if q[0] != pair[0]]
        return urlunsplit(parts._replace(fragment=urlencode([*frag, pair])))
    raise ValueError(
        f"cannot set {sweep.parameter}= in a {scheme}: URI ({base_uri}); "
        "sweep checkpoint: [URIs] or serve the policy over ws://"
    )


def bind_variants(protocol: Any, bindings: dict[str, str]) -> dict[str, str]:
    """Add each unbound variant's URI, derived from its base policy's binding."""
    out = dict(bindings)
    for vid, (sweep, value) in variants(list(protocol.sweeps)).items():
        if not out.get(vid) and (sweep.checkpoint is not None or out.get(sweep.policy)):
            out[vid] = variant_uri(out.get(sweep.policy), sweep, value)
    return out
