"""A small declarative schema for scenario files: every key has a type, default, unit, check and description.

The schema is the one truth for validation, for the resolved ``scenario.toml`` written beside results, and for
the generated reference page ``docs/scenario-reference.md`` (``python -m spherofuse.schema`` writes it; a test
checks it is current).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .errors import InputError

#: the kinds of value a :class:`Key` can take
KINDS = ("float", "int", "bool", "str", "vec3", "float_or_auto", "str_list")


@dataclass(frozen=True)
class Key:
    """One scenario key.

    Parameters
    ----------
    kind : "float", "int", "bool", "str", "vec3", "float_or_auto", "str_list"
    default : default value (``None``: required)
    unit : unit in simulation units ("length", "time", "stress", "1", ...)
    doc : one-line description
    lo, hi : bounds; ``lo_open``/``hi_open`` make them strict
    choices : allowed strings
    """

    kind: str
    default: Any
    unit: str = ""
    doc: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    choices: tuple = ()

    def allowed(self) -> str:
        if self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        parts = []
        if self.kind == "float_or_auto":
            parts.append('"auto" or')
        if self.lo is not None and self.hi is not None:
            lb = "(" if self.lo_open else "["
            rb = ")" if self.hi_open else "]"
            parts.append(f"{self._noun()} in {lb}{self.lo:g}, {self.hi:g}{rb}")
        elif self.lo is not None:
            parts.append(f"{self._noun()} {'>' if self.lo_open else '>='} {self.lo:g}")
        elif self.hi is not None:
            parts.append(f"{self._noun()} {'<' if self.hi_open else '<='} {self.hi:g}")
        else:
            parts.append(self._noun())
        return " ".join(parts)

    def _noun(self) -> str:
        noun = self._bare_noun()
        return ("an " if noun[0] in "aeiou" else "a ") + noun

    def _bare_noun(self) -> str:
        return {"float": "finite number", "float_or_auto": "finite number", "int": "integer",
                "bool": "boolean (true/false)", "str": "string", "vec3": "list of 3 finite numbers",
                "str_list": "list of strings"}[self.kind]

    def coerce(self, path: str, value: Any) -> Any:
        """Check ``value`` against this key; return it normalised or raise :class:`InputError` naming ``path``."""

        def bad(why=""):
            # TOML dates and times as written in the file, not as Python reprs (datetime.date(2024, 1, 1))
            got = value.isoformat() if hasattr(value, "isoformat") else repr(value)
            if len(got) > 40:
                got = got[:37] + "..."
            raise InputError(f"{path}: {why or 'got ' + got}; allowed: {self.allowed()}")

        k = self.kind
        if k == "bool":
            if not isinstance(value, bool):
                bad()
            return value
        if k == "str":
            if not isinstance(value, str):
                bad()
            if self.choices and value not in self.choices:
                bad(f"unknown value {value!r}")
            return value
        if k == "str_list":
            if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
                bad()
            for v in value:
                if self.choices and v not in self.choices:
                    bad(f"unknown value {v!r}")
            return list(value)
        if k == "vec3":
            if not isinstance(value, list | tuple) or len(value) != 3:
                bad()
            out = [self._number(path, v, bad) for v in value]
            return out
        if k == "float_or_auto" and value == "auto":
            return "auto"
        if k == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                if isinstance(value, float) and value.is_integer():
                    value = int(value)
                else:
                    bad()
            self._bounds(value, bad)
            return int(value)
        x = self._number(path, value, bad)
        self._bounds(x, bad)
        return x

    @staticmethod
    def _number(path, v, bad) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            bad()
        x = float(v)
        if not math.isfinite(x):
            bad(f"got {v!r} (NaN and infinity are not allowed)")
        return x

    def _bounds(self, x, bad):
        if self.lo is not None and (x < self.lo or (self.lo_open and x == self.lo)):
            bad(f"got {x!r}")
        if self.hi is not None and (x > self.hi or (self.hi_open and x == self.hi)):
            bad(f"got {x!r}")


def did_you_mean(name: str, allowed) -> str:
    """``"did you mean 'x'? "`` for the allowed name closest to a mistyped ``name`` (difflib), else ``""``."""
    import difflib

    close = difflib.get_close_matches(str(name), [str(a) for a in allowed], n=1, cutoff=0.6)
    return f"did you mean {close[0]!r}? " if close else ""


def resolve_table(path: str, given: Any, keys: dict[str, Key]) -> dict:
    """Validate a TOML table against ``keys``, filling defaults; unknown keys are errors naming the valid ones."""
    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise InputError(f"{path}: expected a table; allowed keys: {', '.join(keys)}")
    for name in given:
        if name not in keys:
            raise InputError(f"{path}.{name}: unknown key; {did_you_mean(name, keys)}allowed keys: "
                             f"{', '.join(keys)}")
    out = {}
    for name, key in keys.items():
        full = f"{path}.{name}" if path else name
        if name in given:
            out[name] = key.coerce(full, given[name])
        elif key.default is None:
            raise InputError(f"{full}: missing required key; allowed: {key.allowed()}")
        else:
            out[name] = key.default
    return out


def _markdown_default(value: Any) -> str:
    if value is None:
        return "required"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, str | list | tuple):
        import json

        return f"`{json.dumps(list(value) if isinstance(value, tuple) else value, ensure_ascii=False)}`"
    return f"`{value!r}`"


def markdown_table(keys: dict[str, Key]) -> list[str]:
    """Rows of a reference table (key, default, unit, allowed values, meaning) for a schema table."""
    lines = ["| key | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for name, spec in keys.items():
        doc = spec.doc.replace("|", "\\|")
        default = _markdown_default(spec.default)
        lines.append(f"| `{name}` | {default} | {spec.unit or '-'} | {spec.allowed()} | {doc} |")
    return lines
