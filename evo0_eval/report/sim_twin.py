"""`report --sim-twin CAMPAIGN`: check the twin matches, read both campaigns' trials through
the report's source (store.reads.queries.ReportQueries), and attach the sim-assisted rows (report/tables/sim_assisted.py) to a report."""

from __future__ import annotations

from typing import Any

from evo0_eval.errors import UserError
from evo0_eval.protocol.disclosure import refuse_hidden
from evo0_eval.protocol.schema import CellKey
from evo0_eval.report.tables.sim_assisted import LABEL, note_lines, sim_assisted_rows

LOCATION = "--sim-twin"


def _cells(protocol: Any) -> set[CellKey]:
    return {c.key for c in protocol.cells()}


def check_twin(real: Any, twin: Any) -> None:
    """The twin must run the real protocol's cells and policies (it is a twin of that
    protocol); anything else is one line naming both."""
    if twin.id == real.id:
        raise UserError(f"campaign {twin.id} cannot be its own sim twin", LOCATION)
    missing = _cells(real.protocol) - _cells(twin.protocol)
    policies = set(real.protocol.policies.all) - set(twin.protocol.policies.all)
    if missing or policies:
        what = (
            f"cell {'/'.join(x for x in sorted(missing, key=str)[0] if x)}"
            if missing
            else f"policy {sorted(policies)[0]}"
        )
        raise UserError(
            f"campaign {twin.id} ({twin.protocol_name}) is not a twin of campaign {real.id} "
            f"({real.protocol_name}): it has no {what}",
            LOCATION,
        )


def wanted(real: list[Any], twin_id: int | None) -> bool:
    """Whether the report gets sim-assisted rows: `--sim-twin`, or a protocol's
    `analysis: {sim_twin: ...}`."""
    return twin_id is not None or any(c.protocol.analysis.sim_twin for c in real)


def attach_sim_twin(report: Any, source: Any, real: list[Any], twin_id: int | None) -> Any:
    """Add `sim_assisted` rows and their labelled lines to `report` (exploratory: the
    pre-registered primary is untouched). `twin_id` (the flag) overrides the protocols'
    `analysis.sim_twin`."""
    for camp in real:
        tid = twin_id if twin_id is not None else camp.protocol.analysis.sim_twin
        if tid is None:
            continue
        twin = source.campaigns([tid])[0]
        refuse_hidden([twin], location=LOCATION)  # its outcomes move every estimate
        check_twin(camp, twin)
        rows, notes = sim_assisted_rows(
            source.cell_trials(camp.id),
            source.cell_trials(twin.id),
            twin_campaign=twin.id,
            baseline=camp.protocol.policies.baseline,
        )
        report.sim_assisted.extend(rows)
        report.notes.extend(note_lines(rows) + notes)
    if not report.sim_assisted:
        report.notes.append(f"{LABEL}: no cell of the twin pairs with the real trials")
    return report
