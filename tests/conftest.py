"""What the test modules share.

``MS``: one millisecond in the emulator's nanoseconds, for virtual times and periods
(``50 * MS``). Import it with ``from tests.conftest import MS``.

Two lanes: ``make check`` runs ``pytest -m "not slow"``, ``make test`` everything. A test is
``slow`` when it crosses processes (it starts the emulator's nodes as processes, or a
process that talks to another one of the test, a server or a tool, and waits on them) or
takes more than a few seconds on its own; a command run to its exit and read (``axebot
--help``) is not. A module made only of such tests says so once with ``pytestmark``.
"""

MS = 1_000_000
