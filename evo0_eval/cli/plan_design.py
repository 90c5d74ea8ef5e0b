"""`plan PROTOCOL --design`: per binary cell, the fixed paired design at the target power and
the cheapest valid stopping design (`stats.designs.search`), side by side; `--write` puts the
recommended `stopping:` blocks into a new protocol version file, so the design is
pre-registered before trial 1."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer

from evo0_eval.errors import ProtocolErrors, UserError

FIELDS = ("rule", "n_max", "size", "power", "ess_h0", "ess_h1", "stopping")


def ring_laws(base: str | None, comp: str | None, shift: float | None):
    """The stated ring laws (baseline, compared) of `--ring-probs` with `--ring-probs-compare`
    or `--ring-shift`, or None when none is given."""
    from evo0_eval.cli.stats_stopping import ring_probs
    from evo0_eval.stats.ring_power import shifted

    if base is None:
        for flag, given in (("--ring-probs-compare", comp), ("--ring-shift", shift)):
            if given is not None:
                raise UserError("needs --ring-probs (the baseline's ring distribution)", flag)
        return None
    if (comp is None) == (shift is None):
        raise UserError("give --ring-probs-compare or --ring-shift (one of them)", "--ring-probs")
    b = tuple(ring_probs("--ring-probs", base))
    if comp is not None:
        c = tuple(ring_probs("--ring-probs-compare", comp))
        if len(c) != len(b):
            raise UserError(f"has {len(c)} rings, --ring-probs {len(b)}", "--ring-probs-compare")
        return b, c
    if shift is None or not abs(shift) < len(b):
        raise UserError(f"must be within ±{len(b) - 1} rings", "--ring-shift")
    return b, shifted(b, shift)


def stage_laws(base: str | None, comp: str | None):
    """The stated laws of stages passed (baseline, compared) of `--stage-probs` and
    `--stage-probs-compare`, or None when neither is given."""
    from evo0_eval.cli.stats_stopping import ring_probs

    if base is None and comp is None:
        return None
    if base is None or comp is None:
        flag = "--stage-probs" if base is None else "--stage-probs-compare"
        raise UserError("give both --stage-probs and --stage-probs-compare", flag)
    b = tuple(ring_probs("--stage-probs", base))
    c = tuple(ring_probs("--stage-probs-compare", comp))
    if len(c) != len(b):
        raise UserError(f"has {len(c)} entries, --stage-probs {len(b)}", "--stage-probs-compare")
    return b, c


def design_rows(
    protocol: Any,
    baseline_rate: float,
    effect: float,
    target: float,
    objective: str,
    rings: tuple[tuple[float, ...], tuple[float, ...]] | None = None,
) -> list[dict[str, Any]]:
    """One entry per cell (ring cells: a simulated search from the stated ring laws
    `rings`, else a note). Each cell is tested at the protocol's stopping alpha over the
    family the written design will make (compared policies x designed cells, Bonferroni, as
    `stopping.units` adjusts a running campaign)."""
    from evo0_eval.stats.designs import search

    cells = protocol.cells()
    binary = [c for c in cells if not c.score.ordinal]
    designed = len(cells) if rings is not None else len(binary)
    family = len(protocol.policies.compare) * max(designed, 1)
    nominal = protocol.stopping.alpha if protocol.stopping else 0.05
    alpha = nominal / family
    p2 = round(min(max(baseline_rate + effect, 0.0), 1.0), 12)
    memo: dict[tuple[float, float], dict[str, Any]] = {}
    out = []
    for c in cells:
        key = c.key
        row: dict[str, Any] = {
            "task": key[0],
            "condition": key[1],
            "level": key[2],
            "p1": baseline_rate,
            "p2": p2,
            "alpha": alpha,
            "objective": objective,
        }
        if c.score.ordinal:
            out.append(ring_design_row(c, row, rings, target, objective, nominal))
            continue
        if (alpha, p2) not in memo:
            memo[(alpha, p2)] = search(
                baseline_rate, p2, target=target, alpha=alpha, objective=objective
            )
        found = memo[(alpha, p2)]
        if found["fixed"] is None:
            out.append(
                {
                    **row,
                    "fixed": None,
                    "recommended": None,
                    "note": f"no fixed design reaches power {target:g} by 400 pairs",
                }
            )
            continue
        fx, rec = found["fixed"], found["recommended"]
        out.append(
            {
                **row,
                "fixed": _part(fx, nominal),
                "recommended": {**_part(rec, nominal), **_extras(rec)},
                "saving_h1": 1 - rec.ess_h1 / fx.ess_h1,
                "saving_average": 1 - (rec.ess_h0 + rec.ess_h1) / (fx.ess_h0 + fx.ess_h1),
                "wald_bound_h1": found["bound"],
                "note": "",
            }
        )
    return out


def ring_design_row(
    cell: Any, row: dict[str, Any], rings: Any, target: float, objective: str, nominal: float
) -> dict[str, Any]:
    """A ring cell's entry: the fixed Brunner-Munzel design and the best sequential rule
    (betting or anytime) at the target power, simulated from the stated ring laws."""
    from evo0_eval.stats.planning import RING_HINT, ring_laws_fit
    from evo0_eval.stats.ring_power import ring_mean, ring_search

    if rings is None:
        return {**row, "fixed": None, "recommended": None, "note": RING_HINT}
    try:
        ring_laws_fit(cell, rings)
    except ValueError as exc:
        raise UserError(str(exc), location="--ring-probs") from None
    row = {**row, "score": "rings", "p1": ring_mean(rings[0]), "p2": ring_mean(rings[1])}
    found = ring_search(rings[0], rings[1], target, row["alpha"], objective)
    fx, rec = found["fixed"], found["recommended"]
    if fx is None or rec is None:
        note = f"no design reaches power {target:g} by 400 pairs (simulated)"
        return {**row, "fixed": None, "recommended": None, "note": note}
    return {
        **row,
        "fixed": _part(fx, nominal),
        "recommended": {**_part(rec, nominal), **_extras(rec)},
        "saving_h1": 1 - rec.ess_h1 / fx.ess_h1,
        "saving_average": 1 - (rec.ess_h0 + rec.ess_h1) / (fx.ess_h0 + fx.ess_h1),
        "wald_bound_h1": None,
        "note": "ring laws as stated; figures simulated (stats.ring_power)",
    }


def _part(d: Any, nominal: float) -> dict[str, Any]:
    """The design's figures and its block; the block states the nominal alpha (the run
    divides it over the family itself, as these figures did)."""
    out = {k: getattr(d, k) for k in FIELDS}
    if "alpha" in out["stopping"]:
        out["stopping"] = {**out["stopping"], "alpha": nominal}
    return out


def _extras(d: Any) -> dict[str, Any]:
    return {
        "looks": list(d.looks) if d.looks else None,
        "spending": d.spending,
        "futility": d.futility,
    }


def print_design(rows: list[dict[str, Any]], as_json: bool) -> None:
    if as_json:
        typer.echo(json.dumps(rows, indent=1))
        return
    for r in rows:
        where = "/".join(x for x in (r["task"], r["condition"], r["level"]) if x)
        if r["recommended"] is None:
            typer.echo(f"{where}: {r['note']}")
            continue
        means = "ring mean " if r.get("score") == "rings" else ""
        typer.echo(
            f"{where}: {means}{r['p1']:g} -> {r['p2']:g}, alpha {r['alpha']:.3g} per cell, "
            f"objective {r['objective']}"
        )
        for label in ("fixed", "recommended"):
            d = r[label]
            extra = ""
            if label == "recommended" and d.get("looks"):
                extra = f" looks {len(d['looks'])} {d['spending']} futility {d['futility']}"
            typer.echo(
                f"  {label:<11} {d['rule']:<16} n_max {d['n_max']:>3}  size {d['size']:.4f}  "
                f"power {d['power']:.3f}  E[pairs] H0 {d['ess_h0']:.1f}  H1 {d['ess_h1']:.1f}"
                f"{extra}"
            )
        bound = r["wald_bound_h1"]
        typer.echo(
            f"  saving {100 * r['saving_h1']:.0f}% under H1, {100 * r['saving_average']:.0f}% "
            f"averaged over H0 and H1"
            + (f" (no valid test needs fewer than {bound:.1f} pairs under H1)" if bound else "")
        )


def bump(version: str) -> str:
    """The next revision: the trailing number raised ("1" -> "2", "v1.3" -> "v1.4"), else
    "-2" appended."""
    import re

    m = re.search(r"(\d+)$", version)
    return version[: m.start()] + str(int(m.group(1)) + 1) if m else f"{version}-2"


def write_design(source: Path, rows: list[dict[str, Any]], out: Path | None) -> Path:
    """A new protocol version: the source's YAML with `version` bumped and each binary task's
    `stopping:` (and `trials`, raised to the design's n_max) set; never over an existing
    file, and only once the written protocol loads."""
    import yaml

    from evo0_eval.protocol import load_protocol

    try:
        doc = yaml.safe_load(source.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise UserError(f"cannot read {source}: {exc}", location="--write") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("tasks"), list):
        raise UserError(
            "--write needs the protocol's tasks written in the file itself (not included)",
            location="--write",
        )
    version = bump(str(doc.get("version", "1")))
    target = out or source.with_name(f"{source.stem}.v{version}{source.suffix or '.yaml'}")
    if target.exists():
        raise UserError(f"{target} exists; give --out for a new file", location="--write")
    by_task = {r["task"]: r["recommended"] for r in rows if r["recommended"]}
    doc["version"] = int(version) if version.isdigit() else version
    for task in doc["tasks"]:
        rec = by_task.get(task.get("id")) if isinstance(task, dict) else None
        if rec is None:
            continue
        task["stopping"] = dict(rec["stopping"])
        task["trials"] = max(int(task.get("trials", 0)), rec["n_max"])
    tmp = target.with_name(f".{target.stem}.tmp{target.suffix}")
    tmp.write_text(yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    try:
        load_protocol(tmp)
    except (ProtocolErrors, UserError, ValueError) as exc:  # it must load, or nothing is kept
        tmp.unlink()
        raise UserError(f"the designed protocol does not load: {exc}", location="--write") from None
    tmp.replace(target)
    return target
