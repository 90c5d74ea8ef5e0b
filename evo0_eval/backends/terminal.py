"""The operator's terminal. With a TTY: rich colours. Without one (the scripted-input
contract): plain text, one line read per prompt, errors as one line on stderr.

Everything printed may carry protocol text (titles, set-up, labels) or what was typed, so
it goes out as plain text (never Rich markup) with control characters made visible: an
ESC or OSC sequence in a protocol cannot drive the operator's terminal. Input is bounded
and decoded leniently: an over-long or non-UTF-8 line is refused and asked again.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable
from typing import IO, TypeVar

from evo0_eval.textsafe import NUL_REFUSAL, has_nul

T = TypeVar("T")

MAX_ANSWER = 10_000  # characters in one typed line (notes included)
ERROR_CHARS = 240  # an error line echoing an answer is cut to this
# What undecodable bytes become: U+FFFD (errors="replace") or lone surrogates
# (surrogateescape, Python's choice for stdin under a C/POSIX locale), which no DB can store.
_UNDECODED = re.compile("[\ufffd\ud800-\udfff]")


def printable(text: str) -> str:
    """Control characters other than newline and tab, shown as \\xNN instead of obeyed (and
    the bidi overrides as \\uNNNN): `textsafe.visible`, the one sanitizer of terminal text."""
    from evo0_eval.textsafe import visible

    return visible(text)


def clip(text: str, limit: int = 80) -> str:
    """At most `limit` characters of `text`, for echoing what someone typed."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


class BadInput(ValueError):
    """A line that cannot be an answer at all (too long, not UTF-8, holding a NUL)."""


class Terminal:
    def __init__(
        self,
        stdin: IO[str] | None = None,
        stdout: IO[str] | None = None,
        stderr: IO[str] | None = None,
        interactive: bool | None = None,
    ):
        self.stdin = stdin or sys.stdin
        self.stdout = stdout or sys.stdout
        self.stderr = stderr or sys.stderr
        _lenient(self.stdin)
        self.interactive = self.stdin.isatty() if interactive is None else interactive
        self._console = None
        if self.interactive:
            from rich.console import Console

            self._console = Console(file=self.stdout, highlight=False)

    def say(self, text: str = "", style: str | None = None) -> None:
        text = printable(text)
        if self._console is not None:
            self._console.print(text, style=style, markup=False, emoji=False)
        else:
            self.stdout.write(text + "\n")
            self.stdout.flush()

    def rule(self, title: str) -> None:
        if self._console is not None:
            from rich.text import Text

            self._console.rule(Text(printable(title)))
        else:
            self.say(f"--- {title} ---")

    def error(self, message: str) -> None:
        message = clip(printable(message), ERROR_CHARS)
        if self._console is not None:
            self._console.print(f"error: {message}", style="bold red", markup=False, emoji=False)
        else:
            self.stderr.write(f"error: {message}\n")
            self.stderr.flush()

    def warn(self, message: str) -> None:
        message = clip(printable(message), ERROR_CHARS)
        if self._console is not None:
            self._console.print(f"warning: {message}", style="yellow", markup=False, emoji=False)
        else:
            self.stderr.write(f"warning: {message}\n")
            self.stderr.flush()

    def ask(self, prompt: str) -> str:
        """One line of input; EOFError when input ends, KeyboardInterrupt on Ctrl-C. A line
        that cannot be an answer prints one error and the same prompt reads the next line."""
        while True:
            try:
                return self._ask_once(prompt)
            except BadInput as exc:
                self.error(str(exc))

    def _ask_once(self, prompt: str) -> str:
        if self._console is not None:
            self._console.print(
                f"{printable(prompt)} ", style="bold cyan", end="", markup=False, emoji=False
            )
        else:
            self.stdout.write(f"{printable(prompt)} ")
        self.stdout.flush()
        line = self._read_line()
        if not self.interactive:
            self.stdout.write("\n")
        return line

    def _read_line(self) -> str:
        try:
            line = self.stdin.readline(MAX_ANSWER + 2)
        except UnicodeDecodeError:
            raise BadInput(
                "that line is not valid UTF-8 (check the terminal's encoding); type it again"
            ) from None
        if not line:
            raise EOFError
        if len(line.rstrip("\r\n")) > MAX_ANSWER:
            n = len(line) + self._drain_line(line)
            raise BadInput(f"answer too long ({n} characters, at most {MAX_ANSWER}); type it again")
        if _UNDECODED.search(line):
            raise BadInput(
                "that line is not valid UTF-8 (check the terminal's encoding); type it again"
            )
        if has_nul(line):  # Ctrl-@: PostgreSQL cannot store it, so no answer may hold one
            raise BadInput(f"that line {NUL_REFUSAL}; type it again")
        return line.rstrip("\r\n")

    def _drain_line(self, head: str) -> int:
        """Skip the rest of an over-long line without holding it; returns its length."""
        n, chunk = 0, head
        while chunk and not chunk.endswith("\n"):
            chunk = self.stdin.readline(1 << 16)
            n += len(chunk)
        return n

    def ask_until(self, prompt: str, parse: Callable[[str], T]) -> T:
        """Ask until `parse` accepts; a rejected answer prints one line and asks again."""
        while True:
            text = self.ask(prompt)
            try:
                return parse(text)
            except ValueError as exc:
                self.error(str(exc))


def _lenient(stream) -> None:
    """Undecodable bytes become U+FFFD (then refused by `_read_line`), never an exception
    that would end the session with the trial's answers in it."""
    reconfigure = getattr(stream, "reconfigure", None)
    if reconfigure is not None and getattr(stream, "errors", "strict") == "strict":
        try:
            reconfigure(errors="replace")
        except (ValueError, OSError):
            pass
