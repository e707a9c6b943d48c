"""The registry of physical terms: one list that the scenario schema, the reference page and the stepping read.

Registering a term (a :class:`~spherofuse.forces.base.Term` subclass) is the one thing needed to add a force:
its table becomes a valid scenario section with validated, documented keys, and :class:`~spherofuse.Simulation`
sets it up and calls its hooks.  The built-in terms register themselves when :mod:`spherofuse.forces.terms` is
imported, which :func:`terms` does on first use; a user's own term is registered with :func:`register_term` (in
Python) or loaded from a file with :func:`spherofuse.plugins.load_plugin` (``--plugin FILE.py``).

Example::

    from spherofuse import register_term
    from spherofuse.forces.base import Term

    @register_term
    class MyForce(Term):
        name = "my_force"
        table = "interactions.my_force"
        ...
"""

from __future__ import annotations

import re

from .errors import InputError

_TERMS: list[type] = []
_BUILTIN: set[type] = set()
_BUILTINS_LOADED = False
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
#: top-level scenario tables that belong to the core schema (a term may not claim them)
CORE_TABLES = ("solver", "sampling", "units", "materials", "spheroids", "layout", "interactions")
#: metrics.csv columns the engine writes itself (Simulation.metrics), and the prefixes of its per-pair and
#: per-spheroid columns: a term may not report a column of these names
ENGINE_METRICS = ("time", "kinetic_energy", "mean_density", "max_abs_J_minus_1", "body_volume_ratio",
                  "overlap_fraction", "dt")
ENGINE_METRIC_PREFIXES = ("com_distance_", "volume_ratio_")
#: per-particle data the engine stores itself in every frame (besides the solver.fields choices)
ENGINE_FIELDS = ("spheroid", "velocity", "position", "x", "v")


def _load_builtins() -> None:
    global _BUILTINS_LOADED
    if not _BUILTINS_LOADED:
        _BUILTINS_LOADED = True
        from .forces import terms as _builtin  # noqa: F401 (registers the built-in terms)


def _problem(cls) -> str | None:
    """Why ``cls`` cannot be registered (None when it can): every part of a term must be declared."""
    from .forces.base import HOOKS, Term
    from .schema import KINDS, Key

    if not (isinstance(cls, type) and issubclass(cls, Term)) or cls is Term:
        return "not a subclass of spherofuse.forces.base.Term"
    if not isinstance(cls.name, str) or not _NAME.match(cls.name):
        return f"name {cls.name!r} must be lower-case letters, digits and underscores"
    if cls.setup.__func__ is Term.setup.__func__:
        return "does not implement setup(scenario, state)"
    if not any(getattr(cls, h) is not getattr(Term, h) for h in HOOKS):
        return f"implements none of the stage hooks ({', '.join(HOOKS)})"
    if cls.table is not None:
        parts = cls.table.split(".")
        if not all(_NAME.match(p) for p in parts) or len(parts) > 2 or (len(parts) == 2 and
                                                                       parts[0] != "interactions"):
            return f"table {cls.table!r} must be 'interactions.NAME' or a top-level NAME"
        if len(parts) == 1 and parts[0] in CORE_TABLES:
            return f"table {cls.table!r} belongs to the core scenario schema"
        if not isinstance(cls.keys, dict) or not all(isinstance(k, Key) for k in cls.keys.values()):
            return "keys must be a dict of spherofuse.schema.Key"
        if not cls.keys:
            return f"table {cls.table!r} declares no keys"
        for key_name, key in cls.keys.items():
            if not isinstance(key_name, str) or not _NAME.match(key_name):
                return f"key {key_name!r} must be lower-case letters, digits and underscores"
            if key.kind not in KINDS:
                return f"key {key_name!r}: kind {key.kind!r} is unknown; allowed kinds: {', '.join(KINDS)}"
            if key.default is not None:
                try:
                    key.coerce(f"{cls.table}.{key_name}", key.default)
                except InputError as exc:
                    return f"default of key {key_name!r} is invalid: {exc}"
    elif cls.keys:
        return "declares keys but no table to hold them"
    if isinstance(cls.order, bool) or not isinstance(cls.order, int):
        return f"order {cls.order!r} must be an integer"
    if not isinstance(cls.title, str):
        return f"title {cls.title!r} must be a string"
    if not isinstance(cls.metric_defaults, dict):
        return "metric_defaults must be a dict of column name -> number"
    for column, default in cls.metric_defaults.items():
        if not isinstance(column, str) or not _NAME.match(column):
            return f"metric_defaults: column {column!r} must be lower-case letters, digits and underscores"
        if isinstance(default, bool) or not isinstance(default, int | float):
            return f"metric_defaults: the default of column {column!r} must be a number, got {default!r}"
    if not isinstance(cls.field_names, tuple) or not all(isinstance(f, str) and _NAME.match(f)
                                                         for f in cls.field_names):
        return f"field_names {cls.field_names!r} must be a tuple of lower-case names"
    if cls.field_names and cls.fields is Term.fields:
        return "declares field_names but does not implement fields(state)"
    if cls.metric_defaults and cls.metrics is Term.metrics:
        return "declares metric_defaults but does not implement metrics(state)"
    return None


def register_term(cls: type, *, source: str | None = None, replace: bool = False,
                  builtin: bool = False) -> type:
    """Register a term class (usable as a decorator); returns it.

    Raises :class:`~spherofuse.errors.InputError` naming the term (and ``source``, the plug-in file, if given) when
    the class is incomplete, or its name or table is taken (unless ``replace``: then the old term is dropped).
    ``builtin`` is for spherofuse's own terms: their tables are resolved (with defaults) in every scenario, a
    user's term's table only where a scenario gives it.
    """
    where = f"plugin {source}: " if source else ""
    why = _problem(cls)
    if why:
        label = getattr(cls, "name", None) or getattr(cls, "__name__", repr(cls))
        raise InputError(f"{where}term {label!r}: {why}")
    if source is not None:
        cls.source = str(source)
    _load_builtins()  # built-ins first, so that a plug-in cannot take their names or tables
    taken = _taken_output(cls)
    if taken:
        raise InputError(f"{where}term {cls.name!r}: {taken}")
    for other in list(_TERMS):
        if other is cls:
            return cls
        clash = other.name == cls.name or (cls.table is not None and other.table == cls.table)
        if clash:
            if replace and other not in _BUILTIN:
                _TERMS.remove(other)
                continue
            what = f"name {cls.name!r}" if other.name == cls.name else f"table [{cls.table}]"
            owner = ("spherofuse" if other in _BUILTIN
                     else f"plugin {other.source}" if other.source else "Python code")
            raise InputError(f"{where}term {cls.name!r}: {what} is already registered by {owner}")
    _TERMS.append(cls)
    if builtin:
        _BUILTIN.add(cls)
    return cls


def _taken_output(cls: type) -> str | None:
    """Why a metrics column or field of ``cls`` clashes with the engine's or another term's (None: no clash)."""
    from .scenario import SOLVER_KEYS

    def owner(other):
        return "spherofuse" if other in _BUILTIN else f"plugin {other.source}" if other.source else "Python code"

    others = [other for other in _TERMS if other is not cls and other.name != cls.name]
    for column in cls.metric_defaults:
        if column in ENGINE_METRICS or column.startswith(ENGINE_METRIC_PREFIXES):
            return f"metrics column {column!r} belongs to the engine's metrics.csv columns"
        for other in others:
            if column in other.metric_defaults:
                return f"metrics column {column!r} is already reported by term {other.name!r} ({owner(other)})"
    for field in cls.field_names:
        if field in SOLVER_KEYS["fields"].choices or field in ENGINE_FIELDS:
            return f"field {field!r} belongs to the engine's per-particle fields"
        for other in others:
            if field in other.field_names:
                return f"field {field!r} is already stored by term {other.name!r} ({owner(other)})"
    return None


def is_builtin(cls: type) -> bool:
    """True for spherofuse's own terms (registered by :mod:`spherofuse.forces.terms`)."""
    return cls in _BUILTIN


def unregister_term(name: str) -> None:
    """Remove a plug-in term (built-in terms cannot be removed)."""
    for cls in list(_TERMS):
        if cls.name == name:
            if cls in _BUILTIN:
                raise InputError(f"term {name!r}: built-in terms cannot be unregistered")
            _TERMS.remove(cls)
            return
    raise InputError(f"term {name!r}: not registered; registered: {', '.join(t.name for t in terms())}")


def terms() -> list[type]:
    """The registered term classes, in registration order (built-ins first)."""
    _load_builtins()
    return list(_TERMS)


def stage_order() -> list[type]:
    """The registered term classes in the order of the stages (by ``order``, ties in registration order)."""
    return sorted(terms(), key=lambda cls: cls.order)


def get_term(name: str) -> type:
    """The registered term class called ``name``."""
    for cls in terms():
        if cls.name == name:
            return cls
    raise InputError(f"term {name!r}: not registered; registered: {', '.join(t.name for t in terms())}")


def tables() -> dict[str, type]:
    """Scenario table path -> term class, for every registered term with a table (registration order)."""
    return {cls.table: cls for cls in terms() if cls.table is not None}


def interaction_names() -> list[str]:
    """The NAMEs of the registered ``[interactions.NAME]`` tables."""
    return [t.split(".", 1)[1] for t in tables() if t.startswith("interactions.")]


__all__ = ["register_term", "unregister_term", "is_builtin", "terms", "stage_order", "get_term", "tables",
           "interaction_names"]
