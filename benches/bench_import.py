"""Import validation of 20,000 rows in ONE cell (10,000 trials x 2 policies) with no
`initial` column: the case that grew with rows x trials per task while each row rebuilt its
task's initial-condition labels. Validation only (the bulk write is timed by bench_report.py).
Usage: python benches/bench_import.py [TRIALS_PER_POLICY]
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    from evo0_eval.protocol.loader import load_protocol
    from evo0_eval.transfer.importer import validate_file

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        (tmp / "p.yaml").write_text(
            "name: one\nversion: '1'\npolicies: {baseline: pi0, compare: [evo0]}\n"
            f"tasks:\n  - {{id: t, title: T, instruction: do, trials: {n}}}\n"
        )
        (tmp / "t.csv").write_text("task,policy,success\n" + "t,pi0,y\nt,evo0,n\n" * n)
        protocol = load_protocol(tmp / "p.yaml").protocol
        t = time.perf_counter()
        trials = validate_file(tmp / "t.csv", protocol)
        elapsed = time.perf_counter() - t
    print(
        f"validate {len(trials)} rows in one cell: {elapsed:.2f} s "
        f"({len(trials) / elapsed:,.0f} rows/s)"
    )


if __name__ == "__main__":
    main()
