"""Run the per-trial executor command for real robots: a list of arguments, never a shell,
with the trial's fields substituted; its exit code, duration and output tail are kept."""

from __future__ import annotations

import subprocess
import time
from dataclasses import dataclass

from evo0_eval.protocol.arms import Executor
from evo0_eval.store.schema import models as m

TAIL_LINES = 20


@dataclass(frozen=True)
class ExecutorResult:
    exit_code: int | None
    duration_s: float
    output_tail: str
    artifact: str | None
    error: str | None = None

    def as_extra(self) -> dict:
        return {
            "executor": {
                "exit_code": self.exit_code,
                "duration_s": round(self.duration_s, 3),
                "output_tail": self.output_tail,
                "error": self.error,
            }
        }


def fields_for(trial: m.Trial) -> dict[str, str]:
    return {
        "policy": trial.policy,
        "task": trial.task,
        "condition": trial.condition or "",
        "level": trial.level or "",
        "initial": trial.initial,
        "trial": str(trial.id),
    }


def run_executor(spec: Executor, trial: m.Trial) -> ExecutorResult:
    values = fields_for(trial)
    argv = [arg.format_map(values) for arg in spec.command]
    artifact = spec.artifact.format_map(values) if spec.artifact else None
    start = time.monotonic()
    try:
        proc = subprocess.run(
            argv, capture_output=True, text=True, timeout=spec.timeout_s, stdin=subprocess.DEVNULL
        )
    except FileNotFoundError:
        return ExecutorResult(
            None, time.monotonic() - start, "", artifact, error=f"executor not found: {argv[0]}"
        )
    except (OSError, ValueError) as exc:  # not executable, a folder, E2BIG, a NUL byte
        why = getattr(exc, "strerror", None) or str(exc)
        return ExecutorResult(
            None,
            time.monotonic() - start,
            "",
            artifact,
            error=f"executor cannot be run: {argv[0]}: {why}",
        )
    except subprocess.TimeoutExpired as exc:
        out = (
            (exc.stdout or b"").decode(errors="replace")
            if isinstance(exc.stdout, bytes)
            else (exc.stdout or "")
        )
        return ExecutorResult(
            None,
            time.monotonic() - start,
            _tail(out),
            artifact,
            error=f"executor timed out after {spec.timeout_s:g} s",
        )
    return ExecutorResult(
        proc.returncode, time.monotonic() - start, _tail(proc.stdout + proc.stderr), artifact
    )


def _tail(text: str) -> str:
    return "\n".join(text.splitlines()[-TAIL_LINES:])
