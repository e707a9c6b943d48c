"""The ``spherofuse`` command line: ``spherofuse VERB ARGS``.

Each verb lives in its own module exposing ``register(subparsers)``, which adds the verb's parser and sets
``func`` (a callable taking the parsed arguments and returning an exit status).  Verb modules keep heavy
imports inside their functions so that ``spherofuse --help`` stays fast.

Exit statuses: 0 success, 2 bad input or usage (one line on stderr, no traceback), 1 failure during the work
(also one line: an unwritable or full disk names the path and the system's reason), 130 interrupted by Ctrl-C,
143 by SIGTERM (128 + the signal, as shells report it).

Library code names the argument or scenario key at fault (``max_mesh_mb: -1 ...``, ``pass force=True``);
:func:`flag_message` turns those names into this verb's flags (``--max-mesh-mb: -1 ...``, ``pass --force``).
"""

from __future__ import annotations

import argparse
import errno
import importlib
import re
import signal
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
        sys.stderr.write(f"{self.prog}: error: {' '.join(message.split())}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="spherofuse", description="Simulate and measure the fusion of cell spheroids.")
    parser.add_argument("--version", action="version", version=f"spherofuse {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    for name in VERB_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def argument_flags(parser: argparse.ArgumentParser, aliases: dict | None = None) -> dict[str, tuple[str, bool]]:
    """Library argument name -> (this verb's flag or metavar, whether it is an on/off switch)."""
    out: dict[str, tuple[str, bool]] = {}
    for action in parser._actions:
        if action.dest in (argparse.SUPPRESS, "help"):
            continue
        switch = isinstance(action, argparse._StoreTrueAction | argparse._StoreFalseAction)
        if action.option_strings:
            flag = max(action.option_strings, key=len)
        else:
            flag = action.metavar if isinstance(action.metavar, str) else action.dest.upper()
        out[action.dest] = (flag, switch)
    for name, flag in (aliases or {}).items():
        out[name] = (flag, flag.startswith("--no-"))
    return out


def flag_message(message: str, flags: dict[str, tuple[str, bool]]) -> str:
    """Rewrite a library message for the command line: ``name:`` -> ``--flag:``, ``name=value`` -> ``--flag value``.

    Only names this verb knows are rewritten; scenario keys (``solver.frames``) and file names stay as they are.
    """
    head, sep, rest = message.partition(": ")
    if sep and head in flags:
        message = flags[head][0] + sep + rest

    def keyword(m: re.Match) -> str:
        name, value = m.group(1), m.group(2)
        if name not in flags:
            return m.group(0)
        flag, switch = flags[name]
        return flag if switch and value == "True" else f"{flag} {value}"

    return re.sub(r"(?<![\w.-])([a-z][a-z0-9_]*)=(True|[^\s;,)]+)", keyword, message)


def _os_message(exc: OSError) -> str:
    """One line for a failure of the machine: the path and the system's reason."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    where = exc.filename if exc.filename is not None else ""
    if exc.errno == errno.ENOSPC:
        reason = "no space left on the device"
    return f"{where}: {reason}" if where else reason


def _terminate(signum, frame):  # SIGTERM ends the work as Ctrl-C does: results so far are closed and kept
    from . import interrupt

    interrupt.request(signum)  # kept even if the exception is raised where it is swallowed (see interrupt)
    raise KeyboardInterrupt


def _quiet_unraisable(unraisable) -> None:
    """A stop request raised where it cannot propagate is recorded (:mod:`.interrupt`), not printed."""
    if issubclass(unraisable.exc_type, KeyboardInterrupt):
        return
    sys.__unraisablehook__(unraisable)


def _install_stop_handlers() -> dict:
    """SIGTERM (and SIGINT unless it is ignored, as in background jobs) stop the work like Ctrl-C."""
    previous = {}
    for sig in (signal.SIGTERM, signal.SIGINT):
        try:
            if sig == signal.SIGINT and signal.getsignal(sig) is not signal.default_int_handler:
                continue
            previous[sig] = signal.signal(sig, _terminate)
        except ValueError:  # not the main thread (a test calling main from a worker): keep the defaults
            pass
    return previous


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    verb_parser = parser._subparsers._group_actions[0].choices[args.verb]
    flags = argument_flags(verb_parser, getattr(args, "flag_aliases", None))
    from . import interrupt

    interrupt.clear()
    previous = _install_stop_handlers()
    hook, sys.unraisablehook = sys.unraisablehook, _quiet_unraisable
    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        sys.stderr.write(f"spherofuse {args.verb}: error: {_one_line(flag_message(str(exc), flags))}\n")
        return exc.exit_code
    except SpherofuseError as exc:
        sys.stderr.write(f"spherofuse {args.verb}: failed: {_one_line(flag_message(str(exc), flags))}\n")
        return exc.exit_code
    except (OSError, MemoryError) as exc:
        text = _os_message(exc) if isinstance(exc, OSError) else "out of memory"
        sys.stderr.write(f"spherofuse {args.verb}: failed: {_one_line(text)}\n")
        return 1
    except KeyboardInterrupt:
        sys.stderr.write(f"spherofuse {args.verb}: interrupted\n")
        return interrupt.exit_status()
    except SystemError:
        # a stop request raised while Numba's dispatcher calls back into Python comes out as SystemError
        # ("returned a result with an exception set"): still the stop, not a crash
        if not interrupt.requested():
            raise
        sys.stderr.write(f"spherofuse {args.verb}: interrupted\n")
        return interrupt.exit_status()
    finally:
        from .io.files import record_prepared

        record_prepared()  # what the verb wrote is spherofuse's: a later --force may replace it
        sys.unraisablehook = hook
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        interrupt.clear()


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


if __name__ == "__main__":
    raise SystemExit(main())
