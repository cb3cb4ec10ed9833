"""What the tests of compiled firmware share: skipping (one line) where the cortex-m3
extra or Debian's arm-none-eabi toolchain is missing, and building the project's firmware
into a test's own folder."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"


def skip_without_toolchain() -> None:
    """Skip the calling test module unless Unicorn, pyelftools and arm-none-eabi-gcc are there."""
    if importlib.util.find_spec("unicorn") is None or importlib.util.find_spec("elftools") is None:
        pytest.skip("unicorn or pyelftools not installed (pip install '.[cortex-m3]')", allow_module_level=True)
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("arm-none-eabi-gcc missing (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)",
                    allow_module_level=True)


def make_firmware(out: Path, *targets: str) -> Path:
    """``make -C firmware`` into ``out`` (all the ELFs, or the ``targets`` named): ``out``."""
    made = subprocess.run(["make", "-C", str(FIRMWARE), f"BUILD={out}", *(f"{out}/{t}" for t in targets)],
                          capture_output=True, text=True, timeout=300)
    assert made.returncode == 0, made.stderr
    return out
