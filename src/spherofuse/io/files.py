"""Output-folder conventions: never overwrite without ``--force``, never leave half-written files."""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from ..errors import InputError


def prepare_output_dir(path: str | os.PathLike, force: bool = False) -> Path:
    """Check that ``path`` may receive results, creating it.

    An existing non-empty folder is refused unless ``force`` is true, in which case its previous
    contents are removed only when the caller has validated all input (call this after validation).

    Raises
    ------
    InputError
        If the folder exists, is not empty and ``force`` is false, or the path is a file.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a folder")
    if out.exists() and any(out.iterdir()):
        if not force:
            raise InputError(f"--out: {out} already holds results; choose another folder or pass --force")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    return out


@contextlib.contextmanager
def atomic_path(final: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``final``; rename it to ``final`` only if the block succeeds.

    Examples
    --------
    >>> with atomic_path("out/table.csv") as tmp:       # doctest: +SKIP
    ...     df.to_csv(tmp)
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".{final.name}.partial")
    try:
        yield tmp
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            if tmp.is_dir():
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                tmp.unlink()
