"""Check and resolve a protocol's `sim:` blocks; every problem comes back with its location.

`validate_sim(loaded)` is what `evo0-eval validate` calls; `resolve_sim(protocol)` is what the
runner calls (it raises `ProtocolErrors`). Both share `_resolve`, so they can never disagree.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel, ValidationError

from evo0_eval.backends.sim import config as C
from evo0_eval.backends.sim.disturbances import DISTURBANCES, Disturbance
from evo0_eval.backends.sim.scenes import SCENES
from evo0_eval.errors import ProtocolErrors
from evo0_eval.protocol.schema import Protocol
from evo0_eval.suggest import did_you_mean
from evo0_eval.textsafe import excerpt

Path = tuple[Any, ...]
Where = Callable[[Path], str]


@dataclass
class ResolvedSim:
    """The typed sim settings of a protocol: one per task, one disturbance per condition level."""

    protocol: C.ProtocolSim
    tasks: dict[str, C.TaskSimBase] = field(default_factory=dict)
    disturbances: dict[tuple[str | None, str | None], Disturbance] = field(default_factory=dict)

    def disturbance(self, condition: str | None, level: str | None) -> Disturbance:
        # the "none" kind needs no field (its `disturbance` has a default)
        return self.disturbances.get((condition, level)) or DISTURBANCES.get("none")()  # type: ignore[call-arg]


def validate_sim(loaded) -> list[str]:
    """`FILE:LINE:COL: message` for every problem in the sim blocks of a loaded protocol."""
    locate = getattr(loaded, "locate", None)
    fallback = str(getattr(loaded, "path", "protocol"))

    def where(path: Path) -> str:
        for n in range(len(path), -1, -1):  # an absent key is reported at its parent
            try:
                return locate(tuple(path[:n])) if locate else fallback
            except (KeyError, IndexError, TypeError, ValueError):
                continue
        return fallback

    return _resolve(loaded.protocol, where)[1]


def resolve_sim(protocol: Protocol) -> ResolvedSim:
    resolved, errors = _resolve(protocol, _dotted)
    if errors:
        raise ProtocolErrors(errors)
    return resolved


def _dotted(path: Path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "protocol"


def _resolve(protocol: Protocol, where: Where) -> tuple[ResolvedSim, list[str]]:
    errors: list[str] = []
    top = _parse(C.ProtocolSim, protocol.sim or {}, ("sim",), where, errors) or C.ProtocolSim()
    resolved = ResolvedSim(protocol=top)
    _check_policies(protocol, (protocol.sim or {}).get("policies"), where, errors)
    for i, task in enumerate(protocol.tasks):
        path = ("tasks", i, "sim")
        if not task.sim:
            errors.append(
                f"{where(('tasks', i))}: task {task.id!r} has no sim block "
                f"(add sim: {{scene: ...}}; scenes: {', '.join(SCENES.names())})"
            )
            continue
        scene = task.sim.get("scene")
        if scene not in SCENES:
            errors.append(f"{where(path + ('scene',))}: {SCENES.unknown(scene)}")
            continue
        parsed = _parse(
            SCENES.get(scene).config_model,  # type: ignore[arg-type]  # known (above)
            task.sim,
            path,
            where,
            errors,
        )
        if parsed is not None:
            resolved.tasks[task.id] = parsed
    for ci, cond in enumerate(protocol.conditions):
        for li, level in enumerate(cond.effective_levels()):
            _resolve_level(protocol, ci, li, level, resolved, where, errors)
    _check_scores(protocol, resolved, where, errors)
    _check_record(protocol, top, where, errors)
    return resolved, list(dict.fromkeys(errors))  # one line per problem, even if shared


def _resolve_level(protocol, ci, li, level, resolved, where, errors) -> None:
    cond = protocol.conditions[ci]
    own = cond.levels and level.sim
    path = ("conditions", ci, "levels", li, "sim") if own else ("conditions", ci, "sim")
    merged = {**(cond.sim or {}), **(level.sim or {})}
    if not merged and (level.instruction or cond.instruction) is not None:
        merged = {"disturbance": "none"}  # only the words change: the scene stays the base's
    kind = merged.get("disturbance")
    if kind is None:
        at = path if (own or cond.sim) else ("conditions", ci)
        errors.append(
            f"{where(at)}: condition {cond.id!r} level {level.id!r} has no sim "
            f"disturbance (known: {', '.join(DISTURBANCES.names())})"
        )
        return
    if kind not in DISTURBANCES:
        errors.append(f"{where(path + ('disturbance',))}: {DISTURBANCES.unknown(kind)}")
        return
    parsed = _parse(DISTURBANCES.get(kind), merged, path, where, errors)
    if parsed is None:
        return
    if parsed.amount and getattr(parsed, parsed.amount[0]) is None:
        name, unit = parsed.amount
        if level.magnitude is None or (level.unit or "").strip().lower() != unit:
            errors.append(
                f"{where(path)}: {kind} needs {name} or a level magnitude in {unit} "
                f"(level {level.id!r} has {level.magnitude} {level.unit or ''})".rstrip()
            )
            return
        parsed = parsed.with_amount(level.magnitude)
    resolved.disturbances[(cond.id, level.id)] = parsed


def _parse(model: type[BaseModel], data: dict, path: Path, where: Where, errors: list[str]):
    if not isinstance(data, dict):
        errors.append(f"{where(path)}: sim block must be a mapping")
        return None
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        for err in exc.errors():
            loc = tuple(err["loc"])
            if err["type"] == "extra_forbidden":
                name = str(loc[-1])
                known = [k for k in model.model_fields if k not in data]
                msg = f"unknown parameter {excerpt(name)}{did_you_mean(name, known)}"
                scene = data.get("scene") or data.get("disturbance")
                msg += f" for {scene!r}" if scene else ""
            else:
                msg = f"{'.'.join(map(str, loc)) + ': ' if loc else ''}{err['msg']}"
            errors.append(f"{where(path + loc)}: {msg}")
        return None


def _check_policies(protocol: Protocol, policies, where: Where, errors: list[str]):
    from evo0_eval.policies.registry import check_uri, schemes

    ids = [*protocol.policies.all, *(s.policy for s in protocol.sweeps)]
    if not isinstance(policies, dict):
        return  # absent, or already reported by the schema
    _check_sweep_bindings(protocol, policies, where, errors)
    for pid, uri in policies.items():
        if not isinstance(uri, str):
            continue
        at = where(("sim", "policies", pid))
        if pid not in ids:
            errors.append(
                f"{at}: unknown policy {pid!r}{did_you_mean(pid, ids)}; "
                f"protocol policies: {', '.join(ids)}"
            )
        scheme = uri.partition(":")[0].lower()
        if scheme not in schemes():
            errors.append(
                f"{at}: unknown policy scheme {scheme!r}{did_you_mean(scheme, schemes())}"
            )
        else:
            try:
                check_uri(uri)
            except ValueError as exc:
                errors.append(f"{at}: {exc}")


def _check_sweep_bindings(protocol: Protocol, policies: dict, where: Where, errors: list[str]):
    """Each variant's URI must be derivable from its swept policy's binding (and valid)."""
    from evo0_eval.policies.registry import check_uri
    from evo0_eval.protocol.schemes import known_scheme
    from evo0_eval.protocol.sweeps import variant_uri, variants

    for vid, (sweep, value) in variants(list(protocol.sweeps)).items():
        base = policies.get(sweep.policy)
        if vid in policies or (sweep.checkpoint is None and not isinstance(base, str)):
            continue
        i = list(protocol.sweeps).index(sweep)
        try:
            uri = variant_uri(base, sweep, value)
            if known_scheme(uri) is not None:
                check_uri(uri)
        except ValueError as exc:
            errors.append(f"{where(('sweeps', i))}: {vid}: {exc}")


def _check_scores(protocol: Protocol, resolved: ResolvedSim, where: Where, errors: list[str]):
    """Each cell's score must be one the scene can compute; each disturbance must fit its scene."""
    seen: set = set()
    for cell in protocol.cells():
        sim = resolved.tasks.get(cell.task.id)
        if sim is None:
            continue
        ti = next(i for i, t in enumerate(protocol.tasks) if t.id == cell.task.id)
        at = where(("tasks", ti, "score"))
        scene = SCENES.get(sim.scene)
        problem = cell.score.scene_problem(sim.scene, scene.check_names, sim)
        if problem and (cell.task.id, problem) not in seen:
            seen.add((cell.task.id, problem))
            errors.append(f"{at}: {problem}")
        dist = (
            resolved.disturbances.get((cell.key.condition, cell.key.level))
            if cell.condition
            else None
        )
        if dist is not None and dist.needs and dist.needs not in scene.features:
            ci = next(i for i, c in enumerate(protocol.conditions) if c.id == cell.condition.id)  # type: ignore[union-attr]  # (dist: a condition)
            errors.append(
                f"{where(('conditions', ci, 'sim'))}: disturbance {dist.disturbance!r} "
                f"does not apply to scene {sim.scene!r} (task {cell.task.id!r}: it has "
                f"no {dist.needs})"
            )


def _check_record(protocol: Protocol, top: C.ProtocolSim, where: Where, errors: list[str]):
    """A sim run records the scene's own cameras, at a rate the control loop hits exactly
    (a LeRobot frame's timestamp is its index over the fps, so frames must be evenly spaced)."""
    from evo0_eval.backends.sim.render import CAMERAS

    rec = protocol.record
    if rec is None or not rec.episodes:
        return
    for i, cam in enumerate(rec.cameras):
        if cam not in CAMERAS:
            errors.append(
                f"{where(('record', 'cameras', i))}: the sim has no camera {cam!r}"
                f"{did_you_mean(cam, CAMERAS)}; sim cameras: {', '.join(CAMERAS)}"
            )
    every = top.control_hz / rec.fps
    if every < 1 or abs(every - round(every)) > 1e-9:
        errors.append(
            f"{where(('record', 'fps'))}: fps {rec.fps} does not divide the sim's control rate "
            f"({top.control_hz:g} Hz); use a divisor of it, e.g. "
            f"{', '.join(str(d) for d in _divisors(top.control_hz))}"
        )


def _divisors(hz: float) -> list[int]:
    whole = int(hz)
    return [d for d in range(1, min(whole, 60) + 1) if whole % d == 0 and hz == whole] or [1]
