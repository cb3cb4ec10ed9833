"""docs/extending.md, executed as written: its files written into an empty folder, its
commands run there in order, and what they print checked against what the page says."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "extending.md"
BLOCK = re.compile(r"^```(\w+)(?: (file=\S+|run))?\n(.*?)^```$", re.MULTILINE | re.DOTALL)
PACKAGE = "my-heartbeat-board"


def blocks() -> list[tuple[str, str, str]]:
    """(language, file=PATH or run or "", text) of every fenced block, in page order."""
    return [(lang, what or "", text) for lang, what, text in BLOCK.findall(DOC.read_text())]


@pytest.mark.slow
def test_the_walk_through_runs_as_written(tmp_path):
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    outputs = []
    try:
        for lang, what, text in blocks():
            if what.startswith("file="):
                path = tmp_path / what[len("file="):]
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
            elif what == "run":
                for line in text.strip().splitlines():
                    out = subprocess.run(["bash", "-c", line], cwd=tmp_path, env=env, capture_output=True, text=True,
                                         timeout=600)
                    assert out.returncode == 0, f"{line}\n{out.stdout}\n{out.stderr}"
                    outputs.append((line, out.stdout))
    finally:
        subprocess.run([sys.executable, "-m", "pip", "uninstall", "--quiet", "--yes", PACKAGE], capture_output=True,
                       timeout=300)
    said = dict(outputs)
    assert said['grep -c " 350#" run/can.log'].strip() == "9"           # "9 beats in 2 s"
    assert "heartbeat" in said["axebot networks | grep heartbeat"] and PACKAGE in said["axebot networks | grep heartbeat"]
    assert (tmp_path / "run" / "network.json").exists()


def test_every_block_the_page_shows_is_a_file_a_command_or_a_snippet_of_the_example():
    kinds = [what.split("=")[0] for _, what, _ in blocks()]
    assert kinds.count("file") == 3 and kinds.count("run") == 2
    snippet = next(text for _, what, text in blocks() if not what)
    assert snippet in (REPO / "examples" / "battery_monitor" / "battery_monitor" / "network.toml").read_text()
