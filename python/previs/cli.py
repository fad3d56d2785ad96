"""The ``previs`` command.

Subcommands live in their own modules, each with ``register(subparsers)`` adding its parsers and
setting ``func`` (called with the parsed args, returning an exit code). This module only
dispatches and turns errors into one sentence on stderr with a non-zero exit code; ``--traceback``
shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .errors import PrevisError

# Modules that add subcommands, in the order they appear in --help.
COMMAND_MODULES: list[str] = ["previs.cli_run", "previs.cli_view", "previs.cli_sweep"]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="previs", description="Previsualization by the atomic approach.")
    p.add_argument("--traceback", action="store_true", help="show the full traceback on errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if not getattr(args, "func", None):
        p.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("previs: interrupted", file=sys.stderr)
        return 130
    except (PrevisError, OSError) as e:
        if args.traceback:
            raise
        print(f"previs: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
