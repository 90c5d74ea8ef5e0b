"""What an operator may type at the session's prompts: Enter, `invalid REASON`, `undo`,
`quit`, `help`, parsed into a `Verdict` (a word in the middle of a scoring question is a
`Command` that abandons the trial's unsaved answers). Pure: the session owns the I/O."""

from __future__ import annotations

from dataclasses import dataclass

from evo0_eval.backends.terminal import clip
from evo0_eval.scoring import ScoreError

ROLLOUT_PROMPT = "Enter = rollout finished | invalid REASON | undo | quit | help >"
START_PROMPT = "Enter = start rollout (runs the executor) | invalid REASON | undo | quit | help >"
AFTER_EXEC_PROMPT = "Enter = score it | invalid REASON | undo | quit | help >"
HELP = (
    "At every prompt: invalid REASON = this trial is invalid (a replacement runs at the "
    "end of its cell) | undo = reopen the last saved trial with its answers offered | "
    "quit = stop here (nothing of this trial is saved; run again to resume) | help = this. "
    "Start a note with ' to write a note that begins with one of these words."
)


@dataclass
class Verdict:
    action: str  # "score", "invalid", "undo", "quit", "help"
    reason: str = ""


class Command(Exception):
    """A command typed at a scoring prompt: abandons the trial's unsaved answers."""

    def __init__(self, verdict: Verdict):
        super().__init__(verdict.action)
        self.verdict = verdict


def parse_after_exec(text: str) -> Verdict:
    return parse_verdict(text)


def command_of(text: str) -> Verdict | None:
    """The command a line is (invalid REASON, undo, quit, help), or None for an answer."""
    t = text.strip()
    word, _, rest = t.partition(" ")
    if word.lower() == "invalid":
        if not rest.strip():
            raise ScoreError("say why: invalid REASON (e.g. invalid gripper fault)")
        return Verdict("invalid", rest.strip())
    if t.lower() in ("undo", "quit", "help"):
        return Verdict(t.lower())
    return None


def parse_verdict(text: str) -> Verdict:
    if text.strip() == "":
        return Verdict("score")
    verdict = command_of(text)
    if verdict is None:
        raise ScoreError(
            f"unknown answer {clip(text.strip())!r}: press Enter, or type "
            "invalid REASON, undo, quit or help"
        )
    return verdict
