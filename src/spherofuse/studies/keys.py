"""Validation of study, sensitivity and calibration tables with :class:`spherofuse.schema.Key`, and study limits.

:func:`spherofuse.schema.resolve_table` treats a key without a default as required; study tables have optional
keys without a default (``samples``, ``base``...), so :func:`check_table` validates only the keys given and
leaves the others at their default (``None`` for optional ones).  Messages are those of
:meth:`~spherofuse.schema.Key.coerce`: one line naming the key and the allowed values.
"""

from __future__ import annotations

from typing import Any

from ..errors import InputError
from ..schema import Key, did_you_mean

#: At most this many runs in one study (design points x replicates) or levels on one axis: a resolved point
#: takes a few kB and a fraction of a millisecond to validate, and a run at least a second of work.
MAX_RUNS = 100_000
#: At most this many calibration trials (Optuna keeps every trial in memory; TPE's cost per trial grows with it).
MAX_TRIALS = 10_000
#: Seeds go to numpy's legacy RandomState (SALib, Optuna), which takes 32-bit seeds.
MAX_SEED = 2**32 - 1
#: At most this many sampled columns (series x times) in the results table.
MAX_SERIES_COLUMNS = 10_000


def check_table(where: str, given: Any, keys: dict[str, Key], free: tuple[str, ...] = ()) -> dict:
    """Validate the keys of a TOML table that are given; absent ones take their default.

    Parameters
    ----------
    where : dotted name of the table, for messages (``study``, ``axes.0``...)
    given : the parsed table (``None``: empty)
    keys : the scalar keys, validated by :meth:`Key.coerce`
    free : further allowed keys whose structured values the caller validates (axis values, paths...)

    Raises
    ------
    InputError
        For a table that is not a table, an unknown key (naming the allowed ones) or a bad value.
    """
    allowed = ", ".join([*keys, *free])
    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise InputError(f"{where}: expected a table; allowed keys: {allowed}")
    for name in given:
        if name not in keys and name not in free:
            raise InputError(f"{where}.{name}: unknown key; {did_you_mean(name, [*keys, *free])}allowed keys: "
                             f"{allowed}")
    out = {name: key.coerce(f"{where}.{name}", given[name]) if name in given else key.default
           for name, key in keys.items()}
    out.update({name: given[name] for name in free if name in given})
    return out


def plural(n: int, noun: str, nouns: str | None = None) -> str:
    """``1 run``, ``2 runs``, ``0 runs`` (``nouns`` for irregular plurals)."""
    return f"{n} {noun if n == 1 else (nouns or noun + 's')}"


def check_run_count(where: str, runs: int, what: str, bytes_per_run: int) -> None:
    """Refuse a study of more than :data:`MAX_RUNS` runs, saying how many and the memory they would need."""
    if runs > MAX_RUNS:
        raise InputError(f"{where}: {what} make {runs:.4g} runs, more than the {MAX_RUNS} allowed in one study "
                         f"(resolving them alone would need about {_bytes(runs * bytes_per_run)} of memory); "
                         "split the study or use fewer levels or samples")


def _bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} PB"  # pragma: no cover


class ArgumentError(InputError):
    """Bad value of a function argument of the studies' API (``out``, ``scheduler``, ``workers``...).

    The message starts with the argument's name; :mod:`spherofuse.studies.cli` shows the command-line flag
    that set it instead (:attr:`argument`, :attr:`detail`).
    """

    def __init__(self, argument: str, detail: str):
        super().__init__(f"{argument}: {detail}")
        self.argument = argument
        self.detail = detail
