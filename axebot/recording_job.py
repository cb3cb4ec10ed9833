"""``run.mcap`` written on the machine's other core while this process makes the summary.

After a run two jobs read its files and share nothing: the recording
(``axebot/mcap_record.py``) and the summary (``axebot/report.py``). A forked child
writes the first while the caller does the second; :meth:`RecordingJob.wait` returns
once ``run.mcap`` is whole, so nothing that waits for it (``axebot up`` before it exits,
the summary's "recording" line) sees it unfinished. The file is the one
:func:`write_mcap` writes in this process, byte for byte: the child runs that very
function on the same files.

The child can be forked before the run (``axebot up --inline`` does): it loads the
recorder's libraries (the Foxglove SDK's native library takes a sixth of the recording's
time) while the run goes on in the parent's one thread, then waits for :meth:`start`,
sent once the run's files are closed. A parent that ends without asking closes the pipe
the child waits on, and the child ends without writing.

Only a process with one thread forks (a child of a threaded one inherits the locks the
other threads held, at whatever state); any other writes the file in :meth:`wait`. A
child that fails (an exception, a signal) is not trusted with the file: :meth:`wait`
writes it again here, so an error is raised where it would have been without the child,
with its own message.
"""

from __future__ import annotations

import gc
import os
import signal
import sys
import threading
from pathlib import Path

WRITE = b"w"


class RecordingJob:
    """``run.mcap`` of ``run_dir`` to be written by a child process (or, where no child
    can be forked, by :meth:`wait` itself), once :meth:`start` says the files are whole."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)
        self._pid: int | None = None
        self._go: int | None = None        # the pipe the child waits on
        self._done = False
        if hasattr(os, "fork") and threading.active_count() == 1:
            # what this process has buffered for its terminal is said once, by this process
            sys.stdout.flush()
            sys.stderr.flush()
            waits_on, go = os.pipe()
            pid = os.fork()
            if pid == 0:
                os.close(go)
                os._exit(_child(self.run_dir, waits_on))
            os.close(waits_on)
            self._pid, self._go = pid, go

    def start(self) -> "RecordingJob":
        """The run's files are closed: the child writes ``run.mcap`` now."""
        if self._go is not None:
            os.write(self._go, WRITE)
            os.close(self._go)
            self._go = None
        return self

    def cancel(self) -> None:
        """No recording after all (the run failed before it began): the child ends."""
        if self._go is not None:
            os.close(self._go)
            self._go = None
        if self._pid is not None:
            os.waitpid(self._pid, 0)
            self._pid = None
        self._done = True

    def wait(self) -> None:
        """Return once ``run.mcap`` is whole (at once when it already is)."""
        if self._done:
            return
        self.start()
        self._done = True
        if self._pid is not None:
            _, status = os.waitpid(self._pid, 0)
            self._pid = None
            if os.waitstatus_to_exitcode(status) == 0:
                return
        from axebot.mcap_record import write_mcap
        write_mcap(self.run_dir)


def _child(run_dir: Path, waits_on: int) -> int:
    """The child's whole life: load the recorder, wait to be told, write the file; say
    nothing (the parent says what went wrong when it writes it again), never run the
    parent's exit handlers."""
    try:
        # a Ctrl-C at the terminal stops the run, and the parent still asks for its recording
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        from axebot.mcap_record import write_mcap
        # what write_mcap imports when it starts, and what its reader of the run imports
        import axebot.foxglove_stream, network.conductor, nodes.psoc.config  # noqa: F401,E401
        # what the child has now lives until it ends: no collection of the recording walks it
        gc.freeze()
        if os.read(waits_on, len(WRITE)) != WRITE:
            return 0                    # the parent ended without asking
        write_mcap(run_dir)
        return 0
    except BaseException:      # the parent writes it again and raises what this raised
        return 1
