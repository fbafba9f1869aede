"""`bench`'s parser: a run of one subcommand registers only that one (its start-up loads no other
subcommand's module), with the same arguments and help as in the full parser; help, a missing
or unknown subcommand get the full parser and list every subcommand."""

from __future__ import annotations

import subprocess
import sys

import pytest

from bench.cli import COMMANDS, build_parser, chosen_command, main


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["up", "--duration", "2"], "up"),
        (["--debug", "set", "strategy", "minimax"], "set"),
        (["status", "--debug"], "status"),
        ([], None),
        (["--debug"], None),
        (["-h"], None),
        (["--help", "up"], None),
        (["upp"], None),
        (["--dbc", "x.dbc", "up"], None),
    ],
)
def test_the_chosen_command_is_the_first_argument_after_debug(
    argv: list[str], expected: str | None
) -> None:
    assert chosen_command(argv) == expected


def _help(parser_args: list[str], only: str | None, capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as stop:
        build_parser(only).parse_args(parser_args)
    assert stop.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("name", COMMANDS)
def test_a_subcommand_alone_has_the_help_of_the_full_parser(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    alone = _help([name, "--help"], name, capsys)
    full = _help([name, "--help"], None, capsys)
    assert alone == full
    assert alone.startswith(f"usage: bench {name} ")


def test_a_subcommand_alone_parses_as_in_the_full_parser() -> None:
    argv = ["up", "--vehicle", "full", "--duration", "3", "--node-arg=--rt-priority=10"]
    alone = vars(build_parser("up").parse_args(argv))
    full = vars(build_parser().parse_args(argv))
    assert alone == full
    assert alone["duration"] == 3.0


def test_an_unknown_subcommand_lists_every_one(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["upp"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "invalid choice: 'upp'" in err
    for name in COMMANDS:
        assert f"'{name}'" in err


def test_top_level_help_lists_every_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    out = _help(["--help"], chosen_command(["--help"]), capsys)
    for name in COMMANDS:
        assert name in out


def test_a_run_of_one_subcommand_loads_no_other_subcommand_module() -> None:
    probe = (
        "import sys\n"
        "from bench.cli import main\n"
        "try:\n"
        "    main(['dbc', '--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "print(' '.join(sorted(m for m in sys.modules if m.startswith('bench.cli.'))))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=60, check=True
    )
    assert done.stdout.strip().splitlines()[-1] == "bench.cli.dbc"
