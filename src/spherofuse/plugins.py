"""A user's own physical terms, loaded from a Python file: ``spherofuse run SCENARIO.toml --plugin FILE.py``.

A plug-in file defines one or more :class:`~spherofuse.forces.base.Term` subclasses (see
``examples/plugins/uniform_field.py`` and ``docs/architecture.md``); :func:`load_plugin` imports it and registers
them, so their tables become valid, validated and documented scenario sections.  Code is loaded only from the
command-line flag or this function, never because a scenario file names it.

In Python, either load the file::

    from spherofuse.plugins import load_plugin
    load_plugin("examples/plugins/uniform_field.py")       # -> ["uniform_field"]

or register a class defined in your own code with :func:`spherofuse.register_term`.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import inspect
import os
import sys
from pathlib import Path

from . import registry
from .errors import InputError, SpherofuseError
from .forces.base import Term

_LOADED: dict[str, list[str]] = {}  # resolved path -> term names (a file is loaded once per process)


def load_plugin(path: str | os.PathLike) -> list[str]:
    """Import the plug-in file ``path`` and register the terms it defines; return their names.

    The terms a file registers itself (with :func:`spherofuse.register_term`) count, and every other
    :class:`~spherofuse.forces.base.Term` subclass defined in the file is registered.  Loading the same file again
    returns the same names.  Raises :class:`~spherofuse.errors.InputError` naming the file when it does not exist,
    fails to import, defines no term, or a term is incomplete or takes a name or table already registered.
    """
    path = Path(path)
    label = str(path)
    if path.suffix.lower() != ".py":
        raise InputError(f"plugin {label}: expected a Python file (.py)")
    if not path.exists():
        raise InputError(f"plugin {label}: does not exist")
    if path.is_dir():
        raise InputError(f"plugin {label}: is a folder, not a Python file")
    if not path.is_file():
        raise InputError(f"plugin {label}: is not a regular file")
    key = str(path.resolve())
    if key in _LOADED:
        return list(_LOADED[key])
    before = {cls.name for cls in registry.terms()}
    module_name = f"spherofuse_plugin_{path.stem}_{hashlib.sha1(key.encode()).hexdigest()[:8]}"
    # an explicit loader: the suffix may be upper case (UP.PY), which the default suffix lookup does not know
    loader = importlib.machinery.SourceFileLoader(module_name, str(path))
    spec = importlib.util.spec_from_file_location(module_name, path, loader=loader)
    if spec is None or spec.loader is None:
        raise InputError(f"plugin {label}: cannot be imported")
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except SpherofuseError as exc:
        sys.modules.pop(module_name, None)
        _forget_since(before)
        raise InputError(f"plugin {label}: {exc}") from None
    except (KeyboardInterrupt, GeneratorExit):
        sys.modules.pop(module_name, None)
        _forget_since(before)
        raise
    except BaseException as exc:  # SystemExit too: a plug-in must not end the program while it is imported
        sys.modules.pop(module_name, None)
        _forget_since(before)
        line = _plugin_line(exc, path)
        raise InputError(f"plugin {label}{line}: {describe_exception(exc)}") from exc
    for cls in registry.terms():  # the terms the file registered itself: record where they came from
        if cls.name not in before and cls.source is None:
            cls.source = label
    defined = [obj for _, obj in inspect.getmembers(module, inspect.isclass)
               if issubclass(obj, Term) and obj is not Term and obj.__module__ == module_name
               and not inspect.isabstract(obj) and obj.name]
    registered = {cls for cls in registry.terms()}
    try:
        for cls in sorted(defined, key=lambda c: inspect.getsourcelines(c)[1]):
            if cls not in registered:
                registry.register_term(cls, source=label)
    except InputError:
        _forget_since(before)
        raise
    names = [cls.name for cls in registry.terms() if cls.name not in before]
    if not names:
        raise InputError(f"plugin {label}: defines no term (a subclass of spherofuse.forces.base.Term with a name)")
    _LOADED[key] = names
    return list(names)


def load_plugins(paths) -> list[str]:
    """:func:`load_plugin` for each path (e.g. the ``--plugin`` flags), in order; all the names."""
    names: list[str] = []
    for p in paths or ():
        names += load_plugin(p)
    return names


def loaded_plugins() -> dict[str, list[str]]:
    """Plug-in files loaded in this process (resolved path -> the names of their terms)."""
    return {k: list(v) for k, v in _LOADED.items()}


def describe_exception(exc: BaseException) -> str:
    """``"Type: message"`` of an exception raised by plug-in code (SystemExit: "called sys.exit(...)")."""
    if isinstance(exc, SystemExit):
        return f"called sys.exit({exc.code!r}) (a plug-in may not end the program)"
    return f"{type(exc).__name__}: {exc}"


def _forget_since(before: set[str]) -> None:
    """Drop the terms registered after the snapshot ``before`` (a plug-in that failed half-way)."""
    registry._TERMS[:] = [cls for cls in registry._TERMS if cls.name in before]


def _plugin_line(exc: BaseException, path: Path) -> str:
    """``", line N"`` of the deepest frame of the traceback inside the plug-in file ("" if none)."""
    target = str(path.resolve())
    line = ""
    tb = exc.__traceback__
    while tb is not None:
        if str(Path(tb.tb_frame.f_code.co_filename).resolve()) == target:
            line = f", line {tb.tb_lineno}"
        tb = tb.tb_next
    if not line and isinstance(exc, SyntaxError) and exc.lineno:
        line = f", line {exc.lineno}"
    return line


__all__ = ["load_plugin", "load_plugins", "loaded_plugins"]
