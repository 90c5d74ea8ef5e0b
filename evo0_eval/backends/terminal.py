"""The operator's terminal. With a TTY: rich colours. Without one (the scripted-input
contract): plain text, one line read per prompt, errors as one line on stderr."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import IO, TypeVar

T = TypeVar("T")


class Terminal:
    def __init__(self, stdin: IO[str] | None = None, stdout: IO[str] | None = None,
                 stderr: IO[str] | None = None, interactive: bool | None = None):
        self.stdin = stdin or sys.stdin
        self.stdout = stdout or sys.stdout
        self.stderr = stderr or sys.stderr
        self.interactive = self.stdin.isatty() if interactive is None else interactive
        self._console = None
        if self.interactive:
            from rich.console import Console

            self._console = Console(file=self.stdout, highlight=False)

    def say(self, text: str = "", style: str | None = None) -> None:
        if self._console is not None:
            self._console.print(text, style=style, markup=False)
        else:
            self.stdout.write(text + "\n")
            self.stdout.flush()

    def rule(self, title: str) -> None:
        if self._console is not None:
            self._console.rule(title)
        else:
            self.say(f"--- {title} ---")

    def error(self, message: str) -> None:
        if self._console is not None:
            self._console.print(f"error: {message}", style="bold red", markup=False)
        else:
            self.stderr.write(f"error: {message}\n")
            self.stderr.flush()

    def ask(self, prompt: str) -> str:
        """One line of input; EOFError when input ends, KeyboardInterrupt on Ctrl-C."""
        if self._console is not None:
            self._console.print(f"{prompt} ", style="bold cyan", end="", markup=False)
        else:
            self.stdout.write(f"{prompt} ")
        self.stdout.flush()
        line = self.stdin.readline()
        if not line:
            raise EOFError
        if not self.interactive:
            self.stdout.write("\n")
        return line.rstrip("\r\n")

    def ask_until(self, prompt: str, parse: Callable[[str], T]) -> T:
        """Ask until `parse` accepts; a rejected answer prints one line and asks again."""
        while True:
            text = self.ask(prompt)
            try:
                return parse(text)
            except ValueError as exc:
                self.error(str(exc))
