"""The command line: every command listed with a one-line description, each with --help."""

from __future__ import annotations

import subprocess
import sys

import pytest

from utmr.cli import build_parser, command_names, main

REQUIRED = {"gui", "demo", "header", "convert", "detect", "bench", "compare", "label"}


def test_help_lists_every_command_with_a_description(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    for name in command_names():
        line = next(l for l in out.splitlines() if l.strip().startswith(name + " "))
        assert len(line.split(None, 1)[1]) > 10


def test_required_commands_exist():
    assert REQUIRED <= set(command_names())


@pytest.mark.parametrize("name", sorted(REQUIRED))
def test_each_command_has_help(name, capsys):
    if name not in command_names():
        pytest.fail(f"command {name} is missing")
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args([name, "--help"])
    assert done.value.code == 0
    assert "usage: utmr " + name in capsys.readouterr().out


def test_python_dash_m_is_the_same_command():
    done = subprocess.run([sys.executable, "-m", "utmr", "header", "/nonexistent/x"], capture_output=True, text=True)
    assert done.returncode == 1
    assert done.stderr.strip() == "utmr header: error: /nonexistent/x: no such file or folder"


@pytest.mark.parametrize("error, shown", [
    (PermissionError(13, "Permission denied", "/data/out.json"), "/data/out.json: Permission denied"),
    (OSError(18, "Invalid cross-device link", "/tmp/.a.tmp", None, "/mnt/a.json"), "/mnt/a.json: Invalid cross-device link"),
    (OSError("disk on fire"), "disk on fire"),
])
def test_file_system_errors_become_one_line(monkeypatch, capsys, error, shown):
    import utmr.commands.demo as demo

    def failing(args):
        raise error

    monkeypatch.setattr(demo, "run", failing)
    assert main(["demo", "--out", "x"]) == 1
    assert capsys.readouterr().err == f"utmr demo: error: {shown}\n"
