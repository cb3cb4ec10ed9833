"""Every sub-command's ``--help`` is plain text a user can read in a terminal."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from axebot.cli import COMMANDS, build_parser

ROOT = Path(__file__).resolve().parent.parent
SUB_COMMANDS = [(name,) for name in COMMANDS] + [("can", "timing"), ("can", "fault")]


def help_text(capsys, *argv: str) -> str:
    with pytest.raises(SystemExit) as done:
        build_parser(argv[0]).parse_args([*argv, "--help"])
    assert done.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("argv", SUB_COMMANDS, ids=" ".join)
def test_help_has_no_sphinx_markup(capsys, argv):
    text = help_text(capsys, *argv)
    assert f"usage: axebot {' '.join(argv)}" in text
    assert "`" not in text and not re.search(r":\w+:", text.replace("START_MS:END_MS", "")), text
    assert "::" not in text


def test_schedule_help_gives_the_task_set_format_and_docs_rtos_quotes_it(capsys):
    text = help_text(capsys, "schedule")
    assert "--fail-on-miss" in text and "default: the first 100" in text
    epilog = text.split("task-set file format:", 1)[1]
    example = [line.strip() for line in epilog.splitlines() if line.startswith("    ") and line.strip()]
    assert {"[kernel]", "[[task]]", "[[timer]]"} <= {line.split("#")[0].strip() for line in example}
    assert "Body steps: {compute_us = N}" in epilog
    docs = (ROOT / "docs" / "rtos.md").read_text()
    assert [line for line in example if line not in docs] == []


def test_python_dash_m_axebot_is_the_axebot_command(tmp_path):
    """``python -m axebot`` works where the ``axebot`` script is not on the PATH (a venv not
    activated): the same parser, the same exit codes."""
    done = subprocess.run([sys.executable, "-m", "axebot", "--help"], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: axebot ") and all(name in done.stdout for name in COMMANDS)
    refused = subprocess.run([sys.executable, "-m", "axebot", "goal", "1", "nan?", "0"], capture_output=True,
                             text=True, cwd=tmp_path, timeout=120)
    assert refused.returncode == 2 and refused.stderr.startswith("axebot goal: "), refused.stderr
