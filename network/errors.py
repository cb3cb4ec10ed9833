"""Errors that reach a user as one clear line, never as a traceback."""


class UserError(Exception):
    """Bad input at the edge (CLI argument, scenario key, task-set file).

    The message says what is wrong and what to do; the CLI prints it and exits 2.
    """

    exit_code = 2


class ConfigError(UserError):
    """A scenario or task-set file that cannot be used as written."""
