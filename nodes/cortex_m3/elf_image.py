"""A firmware ELF as the core loads it: the bytes of its loadable segments at their load
addresses (``p_paddr``: initialised data sits in flash, where the startup code copies it
from), its symbols, and the addresses of the instructions the core watches.

The watched instructions are found by scanning the executable sections for their
encodings (ARMv7-M ARM, A7.7): ``WFI`` and ``WFE`` (the core sleeps to the next event),
``B .`` (a branch to itself: an idle loop, slept through the same way), ``CPSIE i`` and
``MSR PRIMASK/BASEPRI/BASEPRI_MAX/FAULTMASK`` (a mask that opens may let a pending
interrupt in at once). A match inside a literal pool or in the second half of a 32-bit
instruction is harmless: the core only ever executes instruction starts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from network.errors import ConfigError

WFI, WFE, BRANCH_SELF, CPSIE_I = 0xBF30, 0xBF20, 0xE7FE, 0xB662
MSR_FIRST = 0xF380            # MSR <spec_reg>, Rn: 0xF38n 0x88ss (ss: SYSm)
MASK_SYSM = (0x10, 0x11, 0x12, 0x13)     # PRIMASK, BASEPRI, BASEPRI_MAX, FAULTMASK


@dataclass
class ElfImage:
    path: Path
    segments: list[tuple[int, bytes]]
    symbols: dict[str, int]
    sleeps: list[int] = field(default_factory=list)      # WFI/WFE addresses
    idle_loops: list[int] = field(default_factory=list)  # B . addresses
    unmasks: list[int] = field(default_factory=list)     # CPSIE i / MSR mask addresses

    @classmethod
    def load(cls, path: str | Path) -> ElfImage:
        from elftools.common.exceptions import ELFError
        from elftools.elf.elffile import ELFFile
        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"elf = {str(path)!r}: no such file (build the firmware first; the "
                              "project's own: make -C firmware, then run from the checkout's top folder)")
        try:
            with path.open("rb") as f:
                elf = ELFFile(f)
                if elf["e_machine"] != "EM_ARM" or elf.elfclass != 32:
                    raise ConfigError(f"elf = {str(path)!r}: not a 32-bit ARM ELF ({elf['e_machine']})")
                segments = [(seg["p_paddr"], seg.data()) for seg in elf.iter_segments()
                            if seg["p_type"] == "PT_LOAD" and seg["p_filesz"] > 0]
                image = cls(path, segments, _symbols(elf))
                for section in elf.iter_sections():
                    if section["sh_type"] == "SHT_PROGBITS" and section["sh_flags"] & 0x4:   # SHF_EXECINSTR
                        image._scan(section["sh_addr"], section.data())
        except (ELFError, OSError, ValueError) as err:
            raise ConfigError(f"elf = {str(path)!r}: not a readable ELF file ({err})") from None
        if not segments:
            raise ConfigError(f"elf = {str(path)!r}: no loadable segments")
        return image

    def word(self, address: int) -> int:
        """A 32-bit word of the image (the vector table's entries)."""
        for base, data in self.segments:
            if base <= address and address + 4 <= base + len(data):
                return int.from_bytes(data[address - base:address - base + 4], "little")
        raise ConfigError(f"{self.path.name}: no vector table entry at 0x{address:08x} in the image")

    def _scan(self, base: int, code: bytes) -> None:
        halves = [int.from_bytes(code[i:i + 2], "little") for i in range(0, len(code) - 1, 2)]
        for i, h in enumerate(halves):
            address = base + 2 * i
            if h in (WFI, WFE):
                self.sleeps.append(address)
            elif h == BRANCH_SELF:
                self.idle_loops.append(address)
            elif h == CPSIE_I or ((h & 0xFFF0) == MSR_FIRST and i + 1 < len(halves)
                                  and (halves[i + 1] & 0xFF00) == 0x8800 and halves[i + 1] & 0xFF in MASK_SYSM):
                self.unmasks.append(address)


def _symbols(elf) -> dict[str, int]:
    table = elf.get_section_by_name(".symtab")
    if table is None:
        return {}
    return {sym.name: sym["st_value"] for sym in table.iter_symbols()
            if sym.name and sym["st_info"]["type"] in ("STT_FUNC", "STT_OBJECT", "STT_NOTYPE")}
