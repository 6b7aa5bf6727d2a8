"""cola_warp.cli: every command line's help names its options' defaults; argument errors are one line."""

import importlib

import pytest

from cola_warp.cli import OneLineParser


def test_help_names_each_default_once():
    p = OneLineParser(prog="tool")
    p.add_argument("--seed", type=int, default=0, help="seed")
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 2], help="sizes")
    p.add_argument("--out", default=None, help="where")
    p.add_argument("--flag", action="store_true", help="a switch")
    p.add_argument("--history", type=int, default=None, help="default 10")
    p.add_argument("--share", type=float, default=0.5, help="share in %%")  # argparse formats every help with %
    text = " ".join(p.format_help().split())
    assert "seed (default: 0)" in text and "sizes (default: 1 2)" in text
    assert "share in % (default: 0.5)" in text
    assert "where (default" not in text and "a switch (default" not in text
    assert text.count("default") == 4  # seed, sizes, share, and "default 10" as written


def test_a_bad_argument_is_one_line_and_exit_code_2(capsys):
    p = OneLineParser(prog="tool")
    p.add_argument("--seed", type=int, default=0, help="seed")
    with pytest.raises(SystemExit) as exit_:
        p.parse_args(["--seed", "x"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and err.count("\n") == 1 and err.startswith("error: ")


CLIS = ["cola_warp.train.__main__", "cola_warp.eval.__main__", "cola_warp.viz.cli", "cola_warp.bench"]


@pytest.mark.parametrize("module", CLIS)
def test_every_option_has_a_help(module):
    mod = importlib.import_module(module)
    stack = [(getattr(mod, "_parser", None) or mod.parser)()]
    while stack:
        p = stack.pop()
        for action in p._actions:
            if action.choices and hasattr(action, "_name_parser_map"):
                stack.extend(action._name_parser_map.values())
            elif action.dest != "help":
                assert action.help, f"{module} {p.prog}: {action.option_strings or action.dest} has no help"
