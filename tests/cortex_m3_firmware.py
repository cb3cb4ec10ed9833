"""What the cortex-m3 test modules share: the skip when the emulator or the toolchain is
missing, and the firmware built once per module into a temporary folder.

Call ``require_toolchain()`` at the top of a module, before importing the node type; the
``build`` fixture is ``make -C firmware`` into its own folder, with this Python for the
build's code generation (cantools)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"


def require_toolchain() -> None:
    try:
        import elftools  # noqa: F401
        import unicorn  # noqa: F401
    except ImportError:
        pytest.skip("unicorn or pyelftools not installed (pip install '.[cortex-m3]')", allow_module_level=True)
    if shutil.which("arm-none-eabi-gcc") is None:
        pytest.skip("arm-none-eabi-gcc missing (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)",
                    allow_module_level=True)


@pytest.fixture(scope="module")
def build(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("firmware")
    made = subprocess.run(["make", "-C", str(FIRMWARE), f"BUILD={out}", f"PYTHON={sys.executable}"],
                          capture_output=True, text=True, timeout=300)
    assert made.returncode == 0, made.stderr
    return out


def network_with_elf(base: str | Path, node: str, elf: Path, tmp_path: Path, name: str) -> Path:
    """A network description: ``base`` with ``node`` running ``elf`` (this test's build)."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    net = tmp_path / f"{name}.toml"
    net.write_text(f'include = "{base}"\nname = "{name}"\n[[node]]\nname = "{node}"\n'
                   f'settings = {{elf = "{elf}"}}\n')
    return net
