"""``--set PATH=VALUE``: change a scenario's parameters on the command line without editing its file.

The paths are the dotted paths of the study files (``materials.cells.youngs_modulus``, ``spheroids.0.radius``,
``solver.frames``); ``*`` matches every index or name of one component (``spheroids.*.particles``), resolved
by :func:`expand_parameter`, which the study files use for their ``parameter`` too.  ``VALUE`` is read
as a TOML value (``400``, ``2.5``, ``true``, ``[0, 0, 1]``, ``"text"``); anything that is not TOML is taken
as a bare string (``--set name=my_run``).  The new values go through the scenario's own validation
(:meth:`spherofuse.scenario.Scenario.with_overrides`), so a bad value is refused with the key and the allowed
values, and they are what the run folder's resolved ``scenario.toml`` records.
"""

from __future__ import annotations

import fnmatch
import tomllib
from typing import TYPE_CHECKING, Any

from .errors import InputError

if TYPE_CHECKING:
    from .scenario import Scenario

OPTION = "--set"


def add_set_option(parser) -> None:
    """Add the repeatable ``--set PATH=VALUE`` option to a verb's parser."""
    parser.add_argument(OPTION, dest="overrides", action="append", default=[], metavar="PATH=VALUE",
                        help="replace one scenario value (repeatable), e.g. --set spheroids.*.particles=400 "
                             "--set materials.cells.youngs_modulus=2; paths as in study files")


def parse_value(text: str) -> Any:
    """A TOML value (number, boolean, array, inline table, quoted string), else the text itself."""
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text


def parse_assignments(items: list[str]) -> list[tuple[str, Any]]:
    """``["PATH=VALUE", ...]`` -> ``[(PATH, value), ...]`` in the order given.

    Raises
    ------
    InputError
        If an item has no ``=`` or an empty path.
    """
    out = []
    for item in items:
        path, sep, value = item.partition("=")
        path = path.strip()
        if not sep or not path:
            raise InputError(f"{OPTION}: {item!r} is not PATH=VALUE (e.g. {OPTION} materials.cells.youngs_modulus=2)")
        out.append((path, parse_value(value.strip())))
    return out


def apply_overrides(scenario, items: list[str]):
    """The scenario with every ``PATH=VALUE`` of ``items`` applied (later items win), validated.

    Raises
    ------
    InputError
        Unknown paths (the message lists the valid ones) or values the scenario refuses.
    """
    if not items:
        return scenario

    overrides: dict[str, Any] = {}
    for pattern, value in parse_assignments(items):
        for path in expand_parameter(scenario, pattern, OPTION):
            overrides[path] = value
    try:
        return scenario.with_overrides(overrides)
    except InputError as exc:
        raise InputError(f"{OPTION}: {exc}") from None


def expand_parameter(base: Scenario, pattern: str, where: str) -> list[str]:
    """Dotted paths matching ``pattern`` (``*`` matches one path component); unknown ones list the valid paths."""
    if not isinstance(pattern, str) or not pattern:
        raise InputError(f"{where}: expected a dotted parameter path such as materials.cells.youngs_modulus")
    valid = base.parameter_paths()
    if "*" in pattern:  # component by component, so that a name holding a "." is one component
        want = pattern.split(".")
        hits = [".".join(map(str, parts)) for parts in base.parameter_parts() if len(parts) == len(want)
                and all(fnmatch.fnmatchcase(str(c), w) for c, w in zip(parts, want, strict=True))]
    else:
        hits = [pattern] if pattern in valid else []
    if not hits:
        import difflib

        from .scenario import summarise_paths

        close = difflib.get_close_matches(pattern, valid, n=4, cutoff=0.6)  # the likely typo's target first
        shown = close + [p for p in valid if p not in close]
        raise InputError(f"{where}: {pattern}: no such parameter; valid: {summarise_paths(shown)}")
    return hits
