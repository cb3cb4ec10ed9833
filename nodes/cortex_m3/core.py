"""A Cortex-M3 core: Unicorn executes the instructions, this module keeps the time and does
what Unicorn leaves out of the M profile, the exception model.

**Time.** The core counts cycles from reset; an instruction costs one cycle, exception
entry ``ENTRY_CYCLES``, a tail-chain ``TAIL_CHAIN_CYCLES``, a return that unstacks
``RETURN_CYCLES`` (docs/cortex-m3.md says where this differs from the silicon). Unicorn
runs a slice of exactly as many instructions as there are cycles to the next event (a
timer's match, a frame's arrival, the grant's end): its ``count`` stop is exact, so what
the firmware does never depends on where a slice happens to end. Where it stops early (a
watched instruction, a register write that changes the schedule, an exception return) the
instructions executed are counted from the last block's start and the stop address; a block
hook keeps that count.

**Sleep.** ``WFI``/``WFE`` and a branch to itself (``B .``, the idle loop of a bare-metal
``main``) are watched: the core jumps to the next event instead of executing them.

**Exceptions** (ARMv7-M ARM B1.5). Unicorn runs everything as Thread mode; the handler
state is kept here: entry pushes the eight-word frame (8-byte aligned, xPSR bit 9), sets
LR to EXC_RETURN and branches through the vector table (VTOR); the handler's return to an
EXC_RETURN value makes Unicorn fault on the fetch, and the core unstacks, or tail-chains to
a pending exception that may now run. Priorities and masks are :mod:`nvic`'s.
"""

from __future__ import annotations

from typing import Callable

from unicorn import UC_ARCH_ARM, UC_HOOK_CODE, UC_HOOK_INTR, UC_MEM_WRITE, UC_MODE_MCLASS, UC_MODE_THUMB, Uc, UcError
from unicorn import arm_const as A

from nodes.cortex_m3.device import Device
from nodes.cortex_m3.elf_image import CPSIE_I, ElfImage
from nodes.cortex_m3.nvic import HARDFAULT, SVCALL, Nvic
from nodes.cortex_m3.scs import SystemControl
from nodes.cortex_m3.systick import SysTick
from nodes.cortex_m3.unicorn_raw import RawUnicorn

ENTRY_CYCLES = 12        # interrupt latency, Cortex-M3 TRM (zero wait states)
TAIL_CHAIN_CYCLES = 6    # back-to-back exceptions without unstacking, Cortex-M3 TRM
RETURN_CYCLES = 10       # this model's cost of an unstacking return (8 words and a branch)

NEVER = 1 << 62
EXCP_SWI = 2             # Unicorn's (QEMU's) number of the SVC exception
FRAME_REGS = (A.UC_ARM_REG_R0, A.UC_ARM_REG_R1, A.UC_ARM_REG_R2, A.UC_ARM_REG_R3, A.UC_ARM_REG_R12,
              A.UC_ARM_REG_LR)


class CoreFault(Exception):
    """The core locked up (a fault while handling a fault, or no handler to take one)."""


class MemoryRegion:
    def __init__(self, name: str, base: int, size: int) -> None:
        self.name, self.base, self.size = name, base, size


class Core:
    def __init__(self, image: ElfImage, clock_hz: int, memory: list[MemoryRegion],
                 irq_count: int, priority_bits: int) -> None:
        self.image = image
        self.clock_hz = clock_hz
        self.uc = uc = Uc(UC_ARCH_ARM, UC_MODE_THUMB | UC_MODE_MCLASS)
        uc.ctl_set_cpu_model(A.UC_CPU_ARM_CORTEX_M3)
        for region in memory:
            uc.mem_map(region.base, region.size)
        for base, data in image.segments:
            try:
                uc.mem_write(base, data)
            except UcError:
                from network.errors import ConfigError
                raise ConfigError(f"{image.path.name}: a segment at 0x{base:08x} ({len(data)} bytes) is outside "
                                  f"the part's memory") from None
        self.nvic = Nvic(irq_count, priority_bits)
        self.systick = SysTick(self)
        self.scs = SystemControl(self, self.nvic, self.systick)
        self.devices: list[Device] = []
        self._events: dict[str, tuple[int, Callable[[], None]]] = {}
        self._cycle = 0                 # outside a slice: now; inside: the slice's start
        self._in_slice = False
        self._block_addr = 0
        self._block_len = 0
        self._block_base = 0            # instructions of the slice before the current block
        self._block_offs: tuple[int, ...] = ()
        self._block_size = 0
        self._blocks: dict[int, tuple[int, tuple[int, ...], int]] = {}   # address -> size, offsets, count
        self._stop: tuple[str, int] | None = None
        self._stop_pending = False
        self.sleeping = False           # in WFI: wakes on an interrupt
        self.idling = False             # in B .: only an exception leaves it
        self.instructions = 0
        self.exceptions_taken = 0
        self.tail_chains = 0
        self.lockup: str | None = None
        self.halted_by: Callable[[], bool] = lambda: False   # a debugger holding the core
        self.max_slice = NEVER          # cycles per Unicorn run at most (a debugger's reaction time)
        self.breakpoints: dict[int, int] = {}                # address -> Unicorn hook handle
        self.at_breakpoint = False
        self.step_pending = False       # run one instruction (or one exception entry), then halt
        self._skip_break = -1           # resuming from a breakpoint: its first execution passes
        self.cut_cycle = NEVER          # a send ends the window: no cycle at or after this one runs
        self.raw = RawUnicorn(uc)
        self.raw.block_hook(self._on_block)
        uc.hook_add(UC_HOOK_INTR, self._on_interrupt)
        for kind, addresses in (("sleep", image.sleeps), ("idle", image.idle_loops), ("unmask", image.unmasks)):
            for address in addresses:
                uc.hook_add(UC_HOOK_CODE, self._watch(kind), begin=address, end=address)
        self.add_device(self.scs)
        self._reset()

    def _reset(self) -> None:
        vtor = self.scs.vtor
        self.uc.reg_write(A.UC_ARM_REG_MSP, self.image.word(vtor))
        self.uc.reg_write(A.UC_ARM_REG_SP, self.image.word(vtor))
        self.pc = self.image.word(vtor + 4) & ~1

    # ------------------------------------------------------------------ peripherals
    def add_device(self, device: Device) -> None:
        self.devices.append(device)

        base, mem_write = device.base, self.raw.mem_write

        def access(_engine, kind: int, address: int, size: int, value: int, _user) -> None:
            if kind == UC_MEM_WRITE:
                device.write(address - base, size, value)
            else:       # the load reads what is put there now
                mem_write(address, (device.read(address - base, size) & ((1 << (8 * size)) - 1)).to_bytes(size, "little"))
        self.raw.access_hook(base, base + device.size - 1, access)

    @property
    def cycle(self) -> int:
        """Now: inside a slice, the cycle of the instruction being executed."""
        if not self._in_slice:
            return self._cycle
        return self._cycle + self._block_base + self._executed_in_block(self.raw.pc())

    @property
    def elapsed_cycles(self) -> int:
        """The cycle count as of the last slice's end (safe to read from another thread)."""
        return self._cycle

    def schedule(self, name: str, cycle: int | None, action: Callable[[], None]) -> None:
        """The one pending event of ``name`` (replacing any); None cancels it."""
        if cycle is None:
            self._events.pop(name, None)
        else:
            self._events[name] = (cycle, action)
        if self._in_slice:
            self.stop_slice()

    def next_event(self) -> int:
        return min((c for c, _ in self._events.values()), default=NEVER)

    def pend_exception(self, number: int) -> None:
        self.nvic.pend(number)
        if self._in_slice:
            self.stop_slice()

    def set_irq(self, irq: int, level: bool) -> None:
        self.nvic.set_level(irq, level)
        if self._in_slice and level:
            self.stop_slice()

    def stop_slice(self) -> None:
        """End the slice at the next block boundary. Not at once: Unicorn stopped inside a
        memory access restarts the instruction, which would repeat the access."""
        if self._in_slice:
            self._stop_pending = True

    # ------------------------------------------------------------------ running
    def run(self, limit: int) -> None:
        """Run until cycle ``limit`` (exclusive), or until the cut a send set."""
        while not self.lockup and not self.halted_by():
            end = min(limit, self.cut_cycle)
            if self._cycle >= end:
                return
            self._fire_due()
            if self._take_exception():
                continue
            horizon = min(self.next_event(), end)
            if self.idling or self.sleeping:
                if self.sleeping and self.nvic.next_to_take(masks=False) is not None:
                    self.sleeping = False            # WFI wakes even with PRIMASK set (B1.5.19)
                    continue
                self._cycle = max(self._cycle, horizon)
                continue
            if self.step_pending:
                self._slice(1)
                self.step_pending, self.at_breakpoint = False, True
                continue
            if horizon > self._cycle:
                self._slice(min(horizon - self._cycle, self.max_slice))

    def _fire_due(self) -> None:
        while True:
            due = [(c, name) for name, (c, _) in self._events.items() if c <= self._cycle]
            if not due:
                return
            _, name = min(due)
            _, action = self._events.pop(name)
            action()

    def _slice(self, budget: int) -> None:
        uc = self.uc
        self._block_base, self._block_len, self._block_addr, self._block_size = 0, 0, self.pc, 0
        self._stop = None
        self._stop_pending = False
        if self.pc != self._skip_break:
            self._skip_break = -1
        self._in_slice = True
        error = None
        try:
            uc.emu_start(self.pc | 1, 0xFFFFFFFF, 0, budget)
        except UcError as err:
            error = err
        finally:
            self._in_slice = False
        pc = uc.reg_read(A.UC_ARM_REG_PC)
        stop = self._stop
        if stop is None and error is None:
            done = budget                                       # the count ran out: exact
        elif stop is not None and stop[0] in ("sleep", "idle", "unmask", "break"):
            done = self._block_base + self._executed_in_block(stop[1])
        elif stop is not None and stop[0] in ("block", "return", "svc"):   # the rest of the block ran
            done = self._block_base + self._block_len
        else:
            done = self._block_base + self._executed_in_block(pc)
        self._cycle += done
        self.instructions += done
        self.pc = pc
        if stop is None and error is not None:
            self._fault(f"{error} at pc=0x{pc:08x}")
        elif stop is not None:
            self._after_stop(stop, pc)

    def _after_stop(self, stop: tuple[str, int], pc: int) -> None:
        kind, address = stop
        if kind == "break":
            self.pc, self.at_breakpoint = address, True
        elif kind == "sleep":
            self.pc, self._cycle, self.sleeping = address + 2, self._cycle + 1, True
            self.instructions += 1
        elif kind == "idle":
            self.pc, self.idling = address, True
        elif kind == "unmask":
            self.pc = address + self._unmask(address)
            self._cycle += 1
            self.instructions += 1
        elif kind == "return":
            self._exception_return(pc | 1)
        elif kind == "svc":
            self.pend_exception(SVCALL)
        elif kind == "fault":
            self._fault(f"CPU exception {address} at pc=0x{pc:08x}")

    def _unmask(self, address: int) -> int:
        """Do the watched CPSIE/MSR here (so the next instruction sees the mask open): its size."""
        uc = self.uc
        first = int.from_bytes(uc.mem_read(address, 2), "little")
        if first == CPSIE_I:
            uc.reg_write(A.UC_ARM_REG_PRIMASK, 0)
            return 2
        second = int.from_bytes(uc.mem_read(address + 2, 2), "little")
        value = uc.reg_read(A.UC_ARM_REG_R0 + (first & 0xF)) if (first & 0xF) <= 12 else 0
        sysm = second & 0xFF
        if sysm == 0x10:
            uc.reg_write(A.UC_ARM_REG_PRIMASK, value & 1)
        elif sysm == 0x11:
            uc.reg_write(A.UC_ARM_REG_BASEPRI, value & 0xFF)
        elif sysm == 0x12:
            current = uc.reg_read(A.UC_ARM_REG_BASEPRI)
            if value & 0xFF and (current == 0 or (value & 0xFF) < current):
                uc.reg_write(A.UC_ARM_REG_BASEPRI, value & 0xFF)
        elif sysm == 0x13:
            uc.reg_write(A.UC_ARM_REG_FAULTMASK, value & 1)
        return 4

    # ------------------------------------------------------------------ Unicorn's hooks
    def _on_block(self, _engine, address: int, size: int, _user) -> None:
        self._block_base += self._block_len
        self._block_addr = address
        if self._stop_pending:                 # stopped before this block's first instruction
            self._block_len, self._block_offs, self._block_size = 0, (), 0
            self._stop = ("block", address)
            self.uc.emu_stop()
            return
        block = self._blocks.get(address)
        if block is None or block[0] != size:
            offsets = self._decode_offsets(address, size)
            block = self._blocks[address] = (size, offsets, len(offsets))
        self._block_size, self._block_offs, self._block_len = block

    def _decode_offsets(self, address: int, size: int) -> tuple[int, ...]:
        code = self.uc.mem_read(address, size)
        offsets, i = [], 0
        while i < size:
            offsets.append(i)
            first = code[i + 1] >> 3 if i + 1 < size else 0
            i += 4 if first in (0b11101, 0b11110, 0b11111) else 2      # a 32-bit Thumb-2 instruction
        return tuple(offsets)

    def _executed_in_block(self, pc: int) -> int:
        """Instructions of the current block before ``pc`` (all of them if pc is past it)."""
        if not self._block_addr <= pc < self._block_addr + self._block_size:
            return self._block_len
        delta = pc - self._block_addr
        return sum(1 for o in self._block_offs if o < delta)

    def _watch(self, kind: str):
        def hook(uc, address, size, _user) -> None:
            if kind == "break" and address == self._skip_break:
                self._skip_break = -1
                return
            self._stop = (kind, address)      # exact: Unicorn stops before this instruction
            uc.emu_stop()
        return hook

    # ------------------------------------------------------------------ a debugger's
    def add_breakpoint(self, address: int) -> None:
        if address not in self.breakpoints:
            self.breakpoints[address] = self.uc.hook_add(UC_HOOK_CODE, self._watch("break"), begin=address,
                                                         end=address)

    def remove_breakpoint(self, address: int) -> None:
        handle = self.breakpoints.pop(address, None)
        if handle is not None:
            self.uc.hook_del(handle)

    def resume(self) -> None:
        """Go on from a halt: a breakpoint at the current instruction lets it run once."""
        self.at_breakpoint = False
        self._skip_break = self.pc if self.pc in self.breakpoints else -1

    def _on_interrupt(self, uc, number: int, _user) -> None:
        pc = uc.reg_read(A.UC_ARM_REG_PC)
        if pc >= 0xFFFFFF00:
            self._stop = ("return", pc)
        elif number == EXCP_SWI:
            self._stop = ("svc", pc)
        else:
            self._stop = ("fault", number)
        uc.emu_stop()

    # ------------------------------------------------------------------ exceptions
    def _read_masks(self) -> None:
        uc, nv = self.uc, self.nvic
        nv.primask = bool(uc.reg_read(A.UC_ARM_REG_PRIMASK) & 1)
        nv.faultmask = bool(uc.reg_read(A.UC_ARM_REG_FAULTMASK) & 1)
        nv.basepri = uc.reg_read(A.UC_ARM_REG_BASEPRI) & nv.priority_mask

    def _take_exception(self) -> bool:
        if not self.nvic.pending:
            return False
        self._read_masks()
        number = self.nvic.next_to_take()
        if number is None:
            return False
        self._enter(number, push=True)
        if self.step_pending:                   # a step that takes an exception stops in its handler
            self.step_pending, self.at_breakpoint = False, True
        return True

    def _vector(self, number: int) -> int:
        return int.from_bytes(self.uc.mem_read(self.scs.vtor + 4 * number, 4), "little")

    def _enter(self, number: int, push: bool) -> None:
        uc, nv = self.uc, self.nvic
        handler = self._vector(number)
        if handler == 0 or not handler & 1:
            self._fault(f"exception {number} taken with no valid vector (0x{handler:08x})")
            return
        if push:
            thread = not nv.active
            on_psp = thread and bool(uc.reg_read(A.UC_ARM_REG_CONTROL) & 2)
            sp_reg = A.UC_ARM_REG_PSP if on_psp else A.UC_ARM_REG_MSP
            sp = uc.reg_read(A.UC_ARM_REG_SP)
            xpsr = (uc.reg_read(A.UC_ARM_REG_XPSR) & ~0x1FF) | nv.current
            if sp & 4:
                sp -= 4
                xpsr |= 1 << 9                    # the frame was realigned (CCR.STKALIGN)
            sp -= 32
            words = [uc.reg_read(r) for r in FRAME_REGS] + [self.pc, xpsr]
            try:
                uc.mem_write(sp, b"".join(w.to_bytes(4, "little") for w in words))
            except UcError:
                self._fault(f"stacking for exception {number} at sp=0x{sp:08x} failed")
                return
            uc.reg_write(sp_reg, sp)
            if on_psp:
                uc.reg_write(A.UC_ARM_REG_CONTROL, uc.reg_read(A.UC_ARM_REG_CONTROL) & ~2)
            uc.reg_write(A.UC_ARM_REG_SP, uc.reg_read(A.UC_ARM_REG_MSP))
            uc.reg_write(A.UC_ARM_REG_LR, 0xFFFFFFF1 if not thread else 0xFFFFFFFD if on_psp else 0xFFFFFFF9)
            self._cycle += ENTRY_CYCLES
        else:
            self._cycle += TAIL_CHAIN_CYCLES
            self.tail_chains += 1
        uc.reg_write(A.UC_ARM_REG_XPSR, 1 << 24)          # Thumb, no IT state, flags cleared
        nv.enter(number)
        self.exceptions_taken += 1
        self.pc = handler & ~1
        self.sleeping = self.idling = False

    def _exception_return(self, exc_return: int) -> None:
        uc, nv = self.uc, self.nvic
        nv.leave(nv.current)
        self._read_masks()
        chained = nv.next_to_take()
        if chained is not None:
            uc.reg_write(A.UC_ARM_REG_LR, exc_return)        # the frame stays: the same return follows
            self._enter(chained, push=False)
            return
        on_psp = exc_return & 0xF == 0xD
        sp = uc.reg_read(A.UC_ARM_REG_PSP if on_psp else A.UC_ARM_REG_MSP)
        try:
            raw = uc.mem_read(sp, 32)
        except UcError:
            self._fault(f"unstacking at sp=0x{sp:08x} failed")
            return
        words = [int.from_bytes(raw[i:i + 4], "little") for i in range(0, 32, 4)]
        for reg, value in zip(FRAME_REGS, words[:6]):
            uc.reg_write(reg, value)
        xpsr = words[7]
        sp += 32 + (4 if xpsr & (1 << 9) else 0)
        if on_psp:
            uc.reg_write(A.UC_ARM_REG_PSP, sp)
            uc.reg_write(A.UC_ARM_REG_CONTROL, uc.reg_read(A.UC_ARM_REG_CONTROL) | 2)
        else:
            uc.reg_write(A.UC_ARM_REG_MSP, sp)
        uc.reg_write(A.UC_ARM_REG_SP, sp)
        uc.reg_write(A.UC_ARM_REG_XPSR, xpsr & 0xFF00FC00 | 1 << 24)
        self.pc = words[6] & ~1
        self._cycle += RETURN_CYCLES

    def _fault(self, why: str) -> None:
        """A fault the firmware may handle (HardFault); in HardFault itself the core locks up."""
        if HARDFAULT in self.nvic.active or self._vector(HARDFAULT) in (0, 0xFFFFFFFF):
            self.lockup = why
            return
        self._enter(HARDFAULT, push=True)

    @property
    def ipsr(self) -> int:
        return self.nvic.current
