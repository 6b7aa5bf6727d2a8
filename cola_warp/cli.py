"""What every command line of the package shares: argument errors as one line on stderr, exit code 2, and a
help that keeps the module docstring's lines and names each option's default."""

import argparse
import math
import sys
from collections.abc import Callable
from typing import Any, NoReturn


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The description as written; `(default: X)` after an option's help where X says something."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        unsaid = default is None or default is False or default is argparse.SUPPRESS
        quiet = unsaid or "default" in text or not action.option_strings
        if quiet:
            return text
        shown = " ".join(map(str, default)) if isinstance(default, list | tuple) else default
        return f"{text} (default: {str(shown).replace('%', '%%')})".strip()


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a bad argument prints `error: ...` alone (no usage block) and exits with code 2."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        print(f"error: {message} (see {self.prog} --help)", file=sys.stderr)
        sys.exit(2)


def _bounded(kind: type, above_zero: bool) -> Callable[[str], Any]:
    """An argparse type: a finite `kind` above 0 (`above_zero`) or at least 0."""
    if kind is int:
        bound = "at least 1" if above_zero else "at least 0"
    else:
        bound = "finite and above 0" if above_zero else "finite and at least 0"

    def parse(text: str) -> Any:
        value = kind(text)
        if not (math.isfinite(value) and (value > 0 if above_zero else value >= 0)):
            raise argparse.ArgumentTypeError(f"must be {bound}, got {text}")
        return value

    parse.__name__ = f"{'positive' if above_zero else 'non-negative'} {kind.__name__}"  # argparse's "invalid ... value"
    return parse


positive_int = _bounded(int, above_zero=True)
"""A world count, a step count."""
nonnegative_int = _bounded(int, above_zero=False)
positive_float = _bounded(float, above_zero=True)
"""A duration, a force."""
nonnegative_float = _bounded(float, above_zero=False)
