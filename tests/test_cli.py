"""cola_warp.cli: every command line's help names its options' defaults; argument errors are one line."""

import argparse
import importlib

import pytest

from cola_warp.cli import OneLineParser, nonnegative_float, nonnegative_int, positive_float, positive_int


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


def test_bounded_types_take_what_they_name_and_refuse_the_rest():
    assert positive_int("3") == 3 and nonnegative_int("0") == 0
    assert positive_float("0.5") == 0.5 and nonnegative_float("0") == 0.0
    for parse, bad in ((positive_int, "0"), (nonnegative_int, "-1"), (positive_float, "0"), (positive_float, "nan"),
                       (positive_float, "inf"), (nonnegative_float, "-0.1"), (nonnegative_float, "nan")):  # fmt: skip
        with pytest.raises(argparse.ArgumentTypeError):
            parse(bad)
    with pytest.raises(ValueError):
        positive_int("1.5")


@pytest.mark.parametrize(
    ("module", "argv", "said"),
    [
        ("cola_warp.bench", ["--num-worlds", "0"], "argument --num-worlds: must be at least 1, got 0"),
        ("cola_warp.bench", ["--steps", "-5"], "argument --steps: must be at least 1, got -5"),
        ("cola_warp.bench", ["--objects", "chair"], "argument --objects: invalid choice: 'chair'"),
        ("cola_warp.bench", ["--terrain", "moon"], "argument --terrain: invalid choice: 'moon'"),
        ("cola_warp.eval.__main__", ["carry", "--policy", "a=x", "--seconds", "-1"], "must be finite and above 0"),
        ("cola_warp.eval.__main__", ["wbc", "--seconds", "0"], "argument --seconds: must be finite and above 0"),
        ("cola_warp.eval.__main__", ["sweep", "--policy", "a=x", "--max-force", "nan"], "argument --max-force"),
        ("cola_warp.eval.__main__", ["wbc", "--num-envs", "0"], "argument --num-envs: must be at least 1"),
        ("cola_warp.viz.cli", ["--seconds", "-1"], "argument --seconds: must be finite and at least 0, got -1"),
        ("cola_warp.viz.cli", ["--num-worlds", "0"], "argument --num-worlds: must be at least 1"),
        ("cola_warp.train.__main__", ["replay", "--onnx", "x", "--seconds", "0"], "argument --seconds"),
        ("cola_warp.train.__main__", ["wbc", "--rrd-every", "-2"], "argument --rrd-every: must be at least 0"),
    ],
)
def test_every_cli_refuses_counts_and_durations_out_of_range(module, argv, said, capsys):
    """Before any env is built: a zero world count, a negative step count, an unknown scene or a rollout of no
    length is one line on stderr and exit code 2, not a traceback or a table of zeros."""
    with pytest.raises(SystemExit) as exit_:
        importlib.import_module(module).main(argv)
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and said in err and err.count("\n") == 1
