"""The ``previs`` command.

Subcommands live in their own modules, each with ``register(subparsers)`` adding its parsers and
setting ``func`` (called with the parsed args, returning an exit code). This module only
dispatches and turns errors into one sentence on stderr with a non-zero exit code; ``--traceback``
shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings

from . import trust as _trust
from .errors import PrevisError

# Modules that add subcommands, in the order they appear in --help.
COMMAND_MODULES: list[str] = ["previs.cli_run", "previs.cli_view", "previs.cli_geometry", "previs.cli_sweep"]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="previs", description="Previsualization by the atomic approach.")
    p.add_argument("--traceback", action="store_true", help="show the full traceback on errors")
    _trust.add_option(p, default=False)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return p


def _warning_line(message: Warning | str, category: type[Warning], *_: object, **__: object) -> str:
    """A warning as the command prints it: one line, no source line of previs's own code."""
    return f"previs: warning: {message}\n"


def main(argv: list[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    warnings.formatwarning = _warning_line
    if not getattr(args, "func", None):
        p.print_help()
        return 2
    try:
        with _trust.using(True if args.trust else None):  # every scene the command reads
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
    # `python -m previs.cli` puts the current folder first on the import path; a scene's objects
    # must not be found there (a stray os.py or a planted module would run).
    if sys.path and sys.path[0] in ("", os.getcwd()):
        del sys.path[0]
    sys.exit(main())
