"""The parser itself: ``--version``, the defaults in ``--help``, and the argparse types of the numeric flags."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from crl_sb3.cli import arg_types, build_parser, main
from crl_sb3.cli.parser import COMMANDS
from crl_sb3.version import __version__


def test_version_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out == f"crl-sb3 {__version__}\n"


def test_version_through_python_dash_m():
    out = subprocess.run([sys.executable, "-m", "crl_sb3", "--version"], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout == f"crl-sb3 {__version__}\n"


def _help(capsys: pytest.CaptureFixture[str], command: str) -> str:
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    return " ".join(capsys.readouterr().out.split())  # argparse wraps the help text


@pytest.mark.parametrize(
    ("command", "shown"),
    [
        ("simulate", ["episodes per policy (default: 1000)", "random seed (default: 0)", "(default: default)"]),
        ("discover", ["(default: results/discover)", "transitions to collect (default: 20000)", "(default: 0.01)"]),
        ("train", ["(default: crl_dynamic)", "(default: 30)", "steps between two-mode evaluations (default: 10000)"]),
        ("chat", ["seconds per request (default: 30.0)", "(default: results/chat)", "(default: prompt_embedded)"]),
        ("policy", ["(default: results/policy.json)", "(default: train)"]),
    ],
)
def test_help_shows_the_defaults(capsys, command, shown):
    text = _help(capsys, command)
    for phrase in shown:
        assert phrase in text


def test_help_leaves_out_defaults_that_say_nothing(capsys):
    text = _help(capsys, "train")
    assert "(default: None)" not in text and "(default: False)" not in text
    assert "default 100000) (default" not in text  # a help that names its default says it once


def test_every_command_is_registered():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == [c.__name__.rsplit(".", 1)[1] for c in COMMANDS]


# --- the types ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("convert", "text", "value"),
    [
        (arg_types.int_at_least(0), "0", 0),
        (arg_types.int_at_least(1, 10), "10", 10),
        (arg_types.count(5), "1", 1),
        (arg_types.seed, "4294967295", 2**32 - 1),
        (arg_types.open_probability, "0.05", 0.05),
        (arg_types.seconds, "1e-3", 0.001),
    ],
)
def test_a_type_converts_a_good_value(convert, text, value):
    assert convert(text) == value


@pytest.mark.parametrize(
    ("convert", "text", "message"),
    [
        (arg_types.int_at_least(1), "0", "must be at least 1, got 0"),
        (arg_types.int_at_least(1, 10_000), "10001", "must be at most 10,000, got 10,001"),
        (arg_types.count(5), "-2", "must be at least 1, got -2"),
        (arg_types.seed, "-1", "must be at least 0, got -1"),
        (arg_types.seed, str(2**32), "must be at most 4294967295, got 4294967296"),
        (arg_types.open_probability, "1", "must be in (0, 1), got 1.0"),
        (arg_types.open_probability, "nan", "must be in (0, 1), got nan"),
        (arg_types.seconds, "inf", "must be a finite number of seconds > 0, got inf"),
        (arg_types.seconds, "0", "must be a finite number of seconds > 0, got 0.0"),
    ],
)
def test_a_type_refuses_a_value_out_of_range(convert, text, message):
    with pytest.raises(argparse.ArgumentTypeError, match="^" + message.replace("(", r"\(").replace(")", r"\)")):
        convert(text)


@pytest.mark.parametrize("convert", [arg_types.int_at_least(0), arg_types.count(5), arg_types.seed])
def test_an_int_type_refuses_text_that_is_no_int_as_argparse_does(convert, capsys):
    parser = argparse.ArgumentParser(prog="p")
    parser.add_argument("--n", type=convert)
    with pytest.raises(SystemExit):
        parser.parse_args(["--n", "1.5"])
    assert "argument --n: invalid int value: '1.5'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "--episodes", "0"], "--episodes must be at least 1, got 0"),
        (["simulate", "--episodes", "x"], None),  # argparse's own wording
        (["train", "--eval-freq", "0"], "--eval-freq must be at least 1, got 0"),
        (["chat", "--turns", "100001"], "--turns must be at most 100,000, got 100,001"),
        (["reproduce", "--workers", "0"], "--workers must be at least 1, got 0"),
    ],
)
def test_a_refused_value_is_one_line_with_the_commands_usage(capsys, argv, message):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"usage: crl-sb3 {argv[0]} ")
    if message is None:
        assert f"crl-sb3 {argv[0]}: error: argument {argv[1]}: invalid int value: 'x'" in err
    else:
        assert err.endswith(f"\ncrl-sb3: error: {message}\n")
