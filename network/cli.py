"""The `axebot` command: one entry point, one sub-command per tool.

Each tool lives next to the code it drives and exposes ``register(subparsers)``;
the sub-parser it adds sets ``func=run`` where ``run(args) -> int`` is the exit code.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from network.errors import UserError

INTERNAL_ERROR_EXIT = 70    # EX_SOFTWARE (sysexits.h)

# module path of each tool, in the order `axebot --help` lists them
TOOL_MODULES = (
    "network.launcher",      # up
    "nodes.netpc.client",    # goal, status
    "nodes.rtos.schedule_cli",  # schedule
    "nodes.rtos.trace_cli",  # trace
    "plant.cli",             # plant
    "network.can.cli",       # can
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="axebot",
        description="Emulator of the AxeBot robot's microcontroller network.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module_name in TOOL_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as err:
        print(f"axebot {args.command}: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # the reader of our output went away (`axebot ... | head`): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as err:
        # the last net: a bug must still end in one line, not a traceback
        if os.environ.get("AXEBOT_DEBUG"):
            raise
        print(f"axebot {args.command}: internal error {type(err).__name__}: {err} "
              "(AXEBOT_DEBUG=1 shows the traceback; please report it)", file=sys.stderr)
        return INTERNAL_ERROR_EXIT


if __name__ == "__main__":
    sys.exit(main())
