"""A GDB remote stub (the GDB Remote Serial Protocol, GDB manual appendix E) for the
cortex-m3 node, on 127.0.0.1: ``target remote 127.0.0.1:PORT`` from ``gdb-multiarch``.

While the debugger holds the core (from reset until it attaches, with ``gdb_wait``; from
the attach, at a breakpoint, after a step or a
Ctrl-C), the node's ``advance`` waits: the node does not answer its grant, so the whole
network's virtual time stands still until ``continue``, ``step`` or ``detach``. The target
description is the M profile's (``org.gnu.gdb.arm.m-profile``: r0-r12, sp, lr, pc, xpsr).

Packets: ``?``, ``g``/``G``, ``p``/``P``, ``m``/``M``, ``c``, ``s``, ``Z0``/``z0`` (and
``Z1``/``z1``: all breakpoints are the core's own, none is written into flash), ``D``,
``k``, ``qSupported``, ``qXfer:features:read``, ``qAttached``; others get the empty reply
that tells GDB a packet is not supported.
"""

from __future__ import annotations

import select
import socket
import threading

from unicorn import UcError
from unicorn import arm_const as A

TARGET_XML = ('<?xml version="1.0"?><!DOCTYPE target SYSTEM "gdb-target.dtd"><target version="1.0">'
              '<architecture>arm</architecture><feature name="org.gnu.gdb.arm.m-profile">'
              + "".join(f'<reg name="r{i}" bitsize="32"/>' for i in range(13))
              + '<reg name="sp" bitsize="32" type="data_ptr"/><reg name="lr" bitsize="32"/>'
              '<reg name="pc" bitsize="32" type="code_ptr"/><reg name="xpsr" bitsize="32"/></feature></target>')
REGS = [A.UC_ARM_REG_R0 + i for i in range(13)] + [A.UC_ARM_REG_SP, A.UC_ARM_REG_LR]
PC, XPSR = 15, 16


class GdbStub:
    def __init__(self, node, port: int, wait: bool = False) -> None:
        self.node = node
        self.core = node.core
        self._cond = threading.Condition()
        self._hold = wait               # the debugger holds the core (wait: from reset, until attached)
        self._halt_request = False      # Ctrl-C or an attach: halt at the next slice's end
        self._closing = False
        self._conn: socket.socket | None = None   # the debugger's connection, while one is open
        self.server = socket.create_server(("127.0.0.1", port))
        self.port = self.server.getsockname()[1]
        self.core.halted_by = self._should_halt
        self.core.max_slice = 100_000   # a halt request is seen within 1 ms of core time
        self._thread = threading.Thread(target=self._serve, name="gdb-stub", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ the node's side
    def _should_halt(self) -> bool:
        return self._halt_request or self.core.at_breakpoint

    def run(self, limit: int) -> None:
        """``core.run`` that waits, whenever the debugger holds the core, until it lets go."""
        while True:
            with self._cond:
                while self._hold and not self._closing:
                    self._cond.wait()
            if self._closing:
                self.core.at_breakpoint = self.core.step_pending = False
                self.core.halted_by = lambda: False
            self.core.run(limit)
            if not self._should_halt():
                return
            with self._cond:
                self._hold, self._halt_request = True, False
                self._cond.notify_all()

    # ------------------------------------------------------------------ the debugger's side
    def _serve(self) -> None:
        while not self._closing:
            try:
                conn, _ = self.server.accept()
            except OSError:
                return
            self._conn = conn
            with conn:
                self._halt()
                try:
                    self._session(conn)
                except OSError:
                    pass
                self._release()
            self._conn = None

    def _halt(self) -> None:
        with self._cond:
            self._halt_request = True
            while not self._hold and not self._closing:
                if not self.node.in_advance:
                    self._hold = True             # no grant in progress: the core is still already
                    break
                self._cond.wait(timeout=0.05)
            self._halt_request = False

    def _release(self) -> None:
        with self._cond:
            self.core.resume()
            self._hold = False
            self._cond.notify_all()

    def _session(self, conn: socket.socket) -> None:
        buffer = b""
        while True:
            data = conn.recv(4096)
            if not data:
                return
            buffer += data
            while True:
                buffer = buffer.lstrip(b"+")
                if buffer.startswith(b"\x03"):
                    buffer = buffer[1:]
                    continue
                start, end = buffer.find(b"$"), buffer.find(b"#")
                if start < 0 or end < 0 or len(buffer) < end + 3:
                    break
                packet = buffer[start + 1:end].decode("latin-1")
                buffer = buffer[end + 3:]
                conn.sendall(b"+")
                reply = self._handle(packet, conn)
                if reply is None:
                    return
                self._send(conn, reply)

    @staticmethod
    def _send(conn: socket.socket, reply: str) -> None:
        body = reply.encode("latin-1")
        conn.sendall(b"$" + body + b"#" + f"{sum(body) & 0xFF:02x}".encode())

    def _handle(self, packet: str, conn: socket.socket) -> str | None:
        core, uc = self.core, self.core.uc
        if packet == "?":
            return "S05"
        if packet.startswith("qSupported"):
            return "PacketSize=4000;qXfer:features:read+"
        if packet.startswith("qXfer:features:read:target.xml:"):
            offset, length = (int(x, 16) for x in packet.rsplit(":", 1)[1].split(","))
            chunk = TARGET_XML[offset:offset + length]
            return ("l" if offset + length >= len(TARGET_XML) else "m") + chunk
        if packet == "qAttached":
            return "1"
        if packet == "g":
            return "".join(self._reg(i).to_bytes(4, "little").hex() for i in range(17))
        if packet.startswith("p"):
            n = int(packet[1:], 16)
            return self._reg(n).to_bytes(4, "little").hex() if n <= XPSR else "E01"
        if packet.startswith("P"):
            n, value = packet[1:].split("=")
            self._set_reg(int(n, 16), int.from_bytes(bytes.fromhex(value), "little"))
            return "OK"
        if packet.startswith("G"):
            raw = bytes.fromhex(packet[1:])
            for i in range(min(17, len(raw) // 4)):
                self._set_reg(i, int.from_bytes(raw[4 * i:4 * i + 4], "little"))
            return "OK"
        if packet.startswith("m"):
            address, length = (int(x, 16) for x in packet[1:].split(","))
            try:
                return bytes(uc.mem_read(address, length)).hex()
            except UcError:
                return "E01"
        if packet.startswith("M"):
            where, data = packet[1:].split(":")
            address, _ = (int(x, 16) for x in where.split(","))
            try:
                uc.mem_write(address, bytes.fromhex(data))
            except UcError:
                return "E01"
            return "OK"
        if packet[:2] in ("Z0", "Z1", "z0", "z1"):
            address = int(packet[3:].split(",")[0], 16)
            (core.add_breakpoint if packet[0] == "Z" else core.remove_breakpoint)(address)
            return "OK"
        if packet.startswith("c") or packet.startswith("s"):
            if packet[1:]:
                core.pc = int(packet[1:], 16) & ~1
            core.step_pending = packet.startswith("s")
            return self._go(conn)
        if packet.startswith("D"):
            for address in list(core.breakpoints):
                core.remove_breakpoint(address)
            self._send(conn, "OK")
            return None
        if packet == "k":
            return None
        if packet.startswith("H"):
            return "OK"
        return ""

    def _go(self, conn: socket.socket) -> str | None:
        """Let the core run until it halts again (a breakpoint, the step's end, a Ctrl-C)."""
        self._release()
        while True:
            with self._cond:
                if self._hold:
                    return "S05"
            ready, _, _ = select.select([conn], [], [], 0.05)
            if ready:
                data = conn.recv(1)
                if not data:
                    return None
                if data == b"\x03":
                    self._halt()
                    return "S02"

    def _reg(self, n: int) -> int:
        uc = self.core.uc
        if n == PC:
            return self.core.pc
        if n == XPSR:
            return (uc.reg_read(A.UC_ARM_REG_XPSR) & ~0x1FF) | self.core.ipsr
        return uc.reg_read(REGS[n])

    def _set_reg(self, n: int, value: int) -> None:
        if n == PC:
            self.core.pc = value & ~1
        elif n < PC:
            self.core.uc.reg_write(REGS[n], value)

    def close(self) -> None:
        """Stop listening and end the session: ``close`` alone would not wake the thread
        blocked in ``accept`` or ``recv`` on Linux, and the port would stay open."""
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        for sock in (self.server, self._conn):
            if sock is not None:
                try:
                    sock.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass                  # not connected, or already gone
        self.server.close()
        self._thread.join(timeout=5)
