"""The ``spherofuse`` command line: ``spherofuse VERB ARGS``.

Each verb lives in its own module exposing ``register(subparsers)``, which adds the verb's parser and sets
``func`` (a callable taking the parsed arguments and returning an exit status).  Verb modules keep heavy
imports inside their functions so that ``spherofuse --help`` stays fast.

Exit statuses: 0 success, 2 bad input or usage (one line on stderr, no traceback), 1 failure during the work.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from . import __version__
from .errors import InputError, SpherofuseError

#: Modules that register verbs, in the order their verbs appear in ``--help``.
VERB_MODULES = (
    "spherofuse.commands",          # run, check, demo
    "spherofuse.surface.cli",       # mesh
    "spherofuse.analysis.cli",      # analyze, measure, compare, plot
    "spherofuse.viz.cli",           # render, view, report
    "spherofuse.studies.cli",       # sweep, sensitivity, calibrate
)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit status 2 (argparse's own usage errors)
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="spherofuse", description="Simulate and measure the fusion of cell spheroids.")
    parser.add_argument("--version", action="version", version=f"spherofuse {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    for name in VERB_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        sys.stderr.write(f"spherofuse {args.verb}: error: {exc}\n")
        return exc.exit_code
    except SpherofuseError as exc:
        sys.stderr.write(f"spherofuse {args.verb}: failed: {exc}\n")
        return exc.exit_code
    except KeyboardInterrupt:
        sys.stderr.write(f"spherofuse {args.verb}: interrupted\n")
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
