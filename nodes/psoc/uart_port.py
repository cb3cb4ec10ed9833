"""Where the PSoC's UART bytes go: a log file always, a pseudo-terminal in paced runs.

The pty stands for the serial cable to the supervising computer: open it with any
serial terminal (``python -m serial.tools.miniterm <pty> 115200``). Nobody reading
it must not stall the emulation, so the master side is non-blocking and bytes a
full pty cannot take are dropped and counted, as on an unread serial line.
"""

from __future__ import annotations

import os
import tty
from pathlib import Path

from network.participant import RecordFile


class UartPort:
    def __init__(self, log_path: Path | None, with_pty: bool) -> None:
        self._log = RecordFile(log_path, "wb") if log_path else None
        self._master: int | None = None
        self.pty_path: str | None = None
        self.dropped = 0
        if with_pty:
            master, slave = os.openpty()
            tty.setraw(slave)                 # a serial line: no echo, no line discipline
            os.set_blocking(master, False)
            self._master, self._slave = master, slave
            self.pty_path = os.ttyname(slave)

    def write(self, t_ns: int, data: bytes) -> None:
        if self._log:
            self._log.file.write(data)
            self._log.written(t_ns)
        if self._master is not None:
            try:
                os.write(self._master, data)
            except BlockingIOError:
                self.dropped += len(data)

    def close(self) -> None:
        if self._log:
            self._log.close()
        if self._master is not None:
            os.close(self._master)
            os.close(self._slave)
            self._master = None
