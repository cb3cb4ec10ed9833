"""``run.mcap`` written on the machine's other core while this process makes the summary.

After a run two jobs read its files and share nothing: the recording
(``axebot/mcap_record.py``) and the summary (``axebot/report.py``). A forked child
writes the first while the caller does the second; :meth:`RecordingJob.wait` returns
once ``run.mcap`` is whole, so nothing that waits for it (``axebot up`` before it exits,
the summary's "recording" line) sees it unfinished. The file is the one
:func:`write_mcap` writes in this process, byte for byte: the child runs that very
function on the same files.

Only a process with one thread forks (a child of a threaded one inherits the locks
the other threads held, at whatever state); any other writes the file in ``wait``.
A child that fails (an exception, a signal) is not trusted with the file: ``wait``
writes it again here, so an error is raised where it would have been without the
child, with its own message.
"""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path


class RecordingJob:
    """``run.mcap`` of ``run_dir`` being written by a child process (or, where no child
    can be forked, by :meth:`wait` itself)."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)
        self._pid: int | None = None
        self._done = False
        if hasattr(os, "fork") and threading.active_count() == 1:
            # what this process has buffered for its terminal is said once, by this process
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:
                os._exit(_write_in_child(self.run_dir))
            self._pid = pid

    def wait(self) -> None:
        """Return once ``run.mcap`` is whole (at once when it already is)."""
        if self._done:
            return
        self._done = True
        if self._pid is not None:
            _, status = os.waitpid(self._pid, 0)
            self._pid = None
            if os.waitstatus_to_exitcode(status) == 0:
                return
        from axebot.mcap_record import write_mcap
        write_mcap(self.run_dir)


def _write_in_child(run_dir: Path) -> int:
    """The child's whole life: write the file, say nothing (the parent says what went
    wrong when it writes it again), never run the parent's exit handlers."""
    try:
        from axebot.mcap_record import write_mcap
        write_mcap(run_dir)
        return 0
    except BaseException:      # the parent writes it again and raises what this raised
        return 1
