"""What every command line of the package shares: argument errors as one line on stderr, exit code 2, and a
help that keeps the module docstring's lines and names each option's default."""

import argparse
import sys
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
