"""Input and output files: bounded reads of input files, output folders that ``force`` may replace only when
spherofuse made them, and files never left half-written.

Output folders
--------------
:func:`prepare_output_dir` writes a marker file (:data:`MARKER`) into every folder it creates; the marker is
what lets ``force`` replace the folder later.  A folder without it (a user's project, home, any folder with
other files) is never emptied, nor is the working folder, one of its parents, home, the file-system root or
a folder holding one of the command's inputs, whatever the marker says.

Input files
-----------
:func:`input_file` refuses, before anything is opened, paths that are missing, folders, FIFOs, devices or
sockets (reading ``/dev/zero`` never ends; opening a FIFO blocks until a writer comes), and
:func:`read_text_input` refuses text files larger than a bound.
"""

from __future__ import annotations

import atexit
import contextlib
import datetime as _dt
import json
import os
import shutil
import stat
from collections.abc import Iterable, Iterator
from pathlib import Path

from ..errors import InputError

#: File that marks a folder as written by spherofuse (and so replaceable with ``force``).
MARKER = ".spherofuse"
#: Largest text input (scenario, study, layout CSV, in-vitro table) read: far above any real one.
MAX_TEXT_INPUT_BYTES = 64 * 1024**2
#: Deepest nesting of tables and arrays accepted in a TOML input (real scenarios nest 3 deep).
MAX_TOML_DEPTH = 32


# ------------------------------------------------------------------------------------------------ inputs
def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def input_file(path: str | os.PathLike, what: str) -> Path:
    """Check that ``path`` is an existing regular file, without opening it; return it as a Path.

    Raises
    ------
    InputError
        Naming ``what`` (the argument or key) and the path, if it is missing, unreadable, a folder, a FIFO,
        a device or a socket.
    """
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise InputError(f"{what}: {p} does not exist") from None
    except OSError as exc:
        raise InputError(f"{what}: cannot read {p} ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{what}: {p} is {_kind(st.st_mode)}, not a file")
    return p


def read_text_input(path: str | os.PathLike, what: str, *, max_bytes: int = MAX_TEXT_INPUT_BYTES,
                    encoding: str = "utf-8") -> str:
    """The text of an input file, refused (one line naming ``what`` and the path) if it is not a regular file,
    is larger than ``max_bytes``, cannot be read or is not valid ``encoding``."""
    p = input_file(path, what)
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise InputError(f"{what}: {p} is {size / 1e6:.3g} MB; text inputs are limited to "
                             f"{max_bytes / 1e6:.3g} MB")
        with open(p, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise InputError(f"{what}: cannot read {p} ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise InputError(f"{what}: {p} is larger than {max_bytes / 1e6:.3g} MB")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise InputError(f"{what}: {p} is not {encoding.upper().replace('-SIG', '')} text (byte "
                         f"{exc.start}: {exc.reason})") from None


def toml_depth(text: str) -> int:
    """The deepest nesting of ``[``/``{`` brackets outside strings and comments (a bound, checked cheaply)."""
    depth = deepest = 0
    i, n = 0, len(text)
    quote = ""
    while i < n:
        c = text[i]
        if quote:
            if c == "\\" and quote in ('"', '"""'):
                i += 2
                continue
            if text.startswith(quote, i):
                i += len(quote)
                quote = ""
                continue
        elif c == "#":
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif c in "\"'":
            quote = text[i:i + 3] if text.startswith(c * 3, i) else c
            i += len(quote)
            continue
        elif c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth = max(depth - 1, 0)
        i += 1
    return deepest


def parse_toml(text: str, source: str) -> dict:
    """Parse TOML text; any fault (syntax, nesting beyond :data:`MAX_TOML_DEPTH`) is one InputError line."""
    import tomllib

    # a UTF-8 byte-order mark (Windows editors write one) is not TOML; it carries no content, so it is dropped
    text = text.removeprefix("\ufeff")
    # the scan is a Python loop: run it where it is cheap (any real scenario); a larger text that nests too
    # deep still ends in the RecursionError caught below
    brackets = text.count("[") + text.count("{")
    if brackets > MAX_TOML_DEPTH and len(text) <= 1 << 20 and toml_depth(text) > MAX_TOML_DEPTH:
        raise InputError(f"{source}: not valid TOML here (tables or arrays nested deeper than {MAX_TOML_DEPTH})")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{source}: not valid TOML ({exc})") from None
    except RecursionError:
        raise InputError(f"{source}: not valid TOML here (nested too deep)") from None
    except ValueError as exc:  # e.g. an integer of more digits than Python converts
        raise InputError(f"{source}: not valid TOML ({str(exc).splitlines()[0][:120]})") from None


# ----------------------------------------------------------------------------------------------- outputs
def _summary(names: list[str], limit: int = 4) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")


def _entries(folder: Path) -> list[str]:
    return sorted(p.name + ("/" if p.is_dir() else "") for p in folder.iterdir() if p.name != MARKER)


def marker_of(folder: str | os.PathLike) -> dict | None:
    """The marker of a folder spherofuse made (its JSON: ``written_by``, ``version``, ``created``), else None."""
    p = Path(folder) / MARKER
    try:
        if not p.is_file() or p.stat().st_size > 4096:
            return None
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("written_by") == "spherofuse" else None


def write_marker(folder: str | os.PathLike, purpose: str = "") -> None:
    """Mark ``folder`` as made by spherofuse (so that ``force`` may replace it later), recording what it
    holds now as spherofuse's (nothing, for a folder :func:`prepare_output_dir` just made)."""
    from .. import __version__

    data = {"written_by": "spherofuse", "version": __version__, "purpose": purpose,
            "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "entries": [name.rstrip("/") for name in _entries(Path(folder))]}
    (Path(folder) / MARKER).write_text(json.dumps(data) + "\n", encoding="utf-8")


#: Folders :func:`prepare_output_dir` made in this process; :func:`record_prepared` lists their entries.
_PREPARED: list[Path] = []
atexit.register(lambda: record_prepared())


def record_outputs(folder: str | os.PathLike, names: Iterable[str] | None = None) -> None:
    """Add ``names`` (default: every entry ``folder`` holds now) to the marker's list of entries spherofuse
    wrote; a folder without a marker is left alone.  Only entries in that list (or sub-folders that are
    themselves spherofuse's through and through) are ever removed by ``force``."""
    folder = Path(folder)
    data = marker_of(folder)
    if data is None:
        return
    try:
        new = [n.rstrip("/") for n in _entries(folder)] if names is None else list(names)
        listed = data.get("entries") if isinstance(data.get("entries"), list) else []
        merged = sorted({*map(str, listed), *(n for n in new if not n.endswith(".partial"))})
        if merged == sorted(map(str, listed)):
            return
        data["entries"] = merged
        with atomic_path(folder / MARKER, record=False) as tmp:
            tmp.write_text(json.dumps(data) + "\n", encoding="utf-8")
    except OSError:
        pass  # a folder we cannot update stays conservative: its unlisted entries are refused by force


def record_prepared() -> None:
    """Record everything the folders prepared in this process hold as spherofuse's (they were empty when
    made); called when a verb ends, whether it succeeded or not."""
    while _PREPARED:
        record_outputs(_PREPARED.pop())


def _foreign_entries(folder: Path, data: dict | None) -> list[str]:
    """The entries of a marked ``folder`` that spherofuse did not write (not in its marker's list, and not a
    sub-folder that is spherofuse's through and through)."""
    if data is None:
        return _entries(folder)
    listed = set(map(str, data.get("entries") or [])) if isinstance(data.get("entries"), list) else set()
    foreign = []
    for entry in _entries(folder):
        name = entry.rstrip("/")
        if name in listed and not (folder / name).is_symlink():
            sub = marker_of(folder / name) if entry.endswith("/") else None
            inner = _foreign_entries(folder / name, sub) if sub is not None else []
            if not inner:
                continue
            foreign.extend(f"{name}/{e}" for e in inner)      # named where they are: overlays/notes.png
            continue
        elif entry.endswith("/") and not (folder / name).is_symlink():
            sub = marker_of(folder / name)
            if sub is not None and not _foreign_entries(folder / name, sub):
                continue
        foreign.append(entry)
    return foreign


def protected_reason(folder: Path, inputs: Iterable[str | os.PathLike] = ()) -> str | None:
    """Why ``force`` may never empty ``folder`` (the working folder, a parent of it, home, the root, a folder
    holding an input), or None."""
    try:
        target = folder.resolve()
        cwd = Path.cwd().resolve()
    except OSError:
        return None
    if target == Path(target.anchor):
        return "is the file-system root"
    with contextlib.suppress(RuntimeError, KeyError, OSError):
        if target == Path.home().resolve():
            return "is the home folder"
    if target == cwd:
        return "is the working folder"
    if target in cwd.parents:
        return "holds the working folder"
    for item in inputs:
        try:
            p = Path(item).resolve()
        except (OSError, RuntimeError):
            continue
        if p == target or target in p.parents:
            return f"holds the input {item}"
    return None


def refuse_protected(path: str | os.PathLike, force: bool, inputs: Iterable[str | os.PathLike] = ()) -> None:
    """With ``force``, refuse early (before any work) an existing output folder ``force`` may never replace."""
    out = Path(path)
    if force and out.is_dir():
        why = protected_reason(out, inputs)
        if why is not None:
            raise InputError(f"out: {out} {why}; force never replaces it: choose another folder")


def prepare_output_dir(path: str | os.PathLike, force: bool = False, *,
                       inputs: Iterable[str | os.PathLike] = (), purpose: str = "", set_aside: bool = False) -> Path:
    """Check that ``path`` may receive results, creating it and marking it as spherofuse's.

    An existing non-empty folder is refused unless ``force`` is true; ``force`` replaces only a folder that
    spherofuse made (it holds :data:`MARKER`), and never the working folder, its parents, home, the root or
    a folder holding one of ``inputs``.  Call this after validating all input.

    ``set_aside``: the results ``force`` replaces are moved to a hidden sibling instead of deleted, until
    :func:`settle_output_dir` says whether the new work succeeded (then they are deleted) or not (then they
    are put back, and the new, failed results move to ``<name>.failed``): a run that fails loses nothing.

    Raises
    ------
    InputError
        Naming ``out``: the folder holds results (without ``force``: the message lists them), holds files
        spherofuse did not write, is protected, is a file, or cannot be created or written (with the system's
        reason, e.g. a read-only file system or ``/proc``).
    """
    out, held = check_output_dir(path, force, inputs=inputs)
    try:
        if held and force and set_aside:
            backup = out.with_name(f".{out.name}.previous-{os.getpid()}")
            if backup.exists():
                shutil.rmtree(backup)
            out.rename(backup)
            _SET_ASIDE[out] = backup
        elif held and force:
            shutil.rmtree(out)
        out.mkdir(parents=True, exist_ok=True)
        write_marker(out, purpose)
        _PREPARED.append(out)
        record_outputs(out.parent, [out.name])  # e.g. a run folder's render/ or plots/
    except OSError as exc:
        where = exc.filename or out
        raise InputError(f"out: cannot write into {out} ({where}: {exc.strerror or exc})") from None
    return out


#: results :func:`prepare_output_dir` set aside (folder -> its hidden sibling) until :func:`settle_output_dir`
_SET_ASIDE: dict[Path, Path] = {}


def settle_output_dir(out: str | os.PathLike, succeeded: bool) -> Path | None:
    """End the replacement that ``prepare_output_dir(..., set_aside=True)`` began in ``out``.

    Succeeded: the previous results are deleted.  Failed: the new results move to ``<out>.failed`` (replacing
    an earlier one spherofuse wrote) and the previous results are put back.  Returns where the failed results
    went, or None (succeeded, or nothing was set aside: the failed results then stay in ``out``).
    """
    out = Path(out)
    backup = _SET_ASIDE.pop(out, None)
    if backup is None or not backup.exists():
        return None
    if succeeded:
        shutil.rmtree(backup, ignore_errors=True)
        return None
    record_outputs(out)  # the failed run's own entries, before it moves
    failed = out.with_name(out.name + ".failed")
    if failed.exists() and marker_of(failed) is None:  # not ours: leave it, take a name of our own
        failed = out.with_name(f"{out.name}.failed-{os.getpid()}")
    if failed.exists():
        shutil.rmtree(failed)
    out.rename(failed)
    backup.rename(out)
    record_outputs(out.parent, [failed.name])
    return failed


def check_output_dir(path: str | os.PathLike, force: bool = False, *,
                     inputs: Iterable[str | os.PathLike] = ()) -> tuple[Path, list[str]]:
    """The checks of :func:`prepare_output_dir`, touching nothing (call it before long work); returns the
    folder and what it holds now."""
    out = Path(path)
    inputs = list(inputs)
    record_prepared()  # what this process wrote so far (a library caller never reaches the CLI's record)
    try:
        exists = out.exists()
        if exists and not out.is_dir():
            raise InputError(f"out: {out} exists and is not a folder")
        held = _entries(out) if exists else []
    except OSError as exc:
        raise InputError(f"out: cannot use {out} ({exc.strerror or exc})") from None
    ours = marker_of(out) if exists else None
    if exists:
        refuse_protected(out, force, inputs)  # first: the reason force may never touch it at all
    if held:
        what = (f"results of spherofuse {ours.get('purpose') or ''}".rstrip() if ours
                else f"{len(held)} entries not written by spherofuse")
        if not force:
            raise InputError(f"out: {out} already holds {what} ({_summary(held)}); choose another folder"
                             + (" or pass force=True to replace them" if ours else ""))
        foreign = _foreign_entries(out, ours)
        if foreign:
            raise InputError(f"out: {out} holds {len(foreign)} entries not written by spherofuse "
                             f"({_summary(foreign)}); force replaces only what spherofuse wrote: move them or "
                             "choose a new or empty folder")
    return out, held


def replaceable_file(final: str | os.PathLike, force: bool, signature: bytes | None = None,
                     what: str = "out") -> Path:
    """Check that a single output file may be written: new, or (with ``force``) one spherofuse wrote.

    ``signature``: bytes that a file written by spherofuse holds in its first 4 kB (e.g. the report's
    generator tag, a table's header); a file without them is never replaced.
    """
    final = Path(final)
    if final.is_dir():
        raise InputError(f"{what}: {final} is a folder; give a file name")
    if final.exists() or final.is_symlink():
        if not force:
            raise InputError(f"{what}: {final} exists; choose another file or pass force=True to replace it")
        if not final.is_file():
            raise InputError(f"{what}: {final} is {_kind(os.lstat(final).st_mode)}; never replaced")
        if signature is not None:
            try:
                with open(final, "rb") as fh:
                    head = fh.read(4096)
            except OSError as exc:
                raise InputError(f"{what}: cannot read {final} ({exc.strerror or exc})") from None
            if signature not in head:
                raise InputError(f"{what}: {final} was not written by spherofuse; force replaces only "
                                 "spherofuse's own results: choose another file")
    return final


def writable_folder(path: str | os.PathLike, what: str = "out") -> Path:
    """Create ``path`` (and its parents) if needed; an OS refusal is one InputError naming ``what``."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
        if not os.access(p, os.W_OK | os.X_OK):
            raise PermissionError(13, "Permission denied", str(p))
    except OSError as exc:
        raise InputError(f"{what}: cannot write into {p} ({exc.strerror or exc})") from None
    return p


@contextlib.contextmanager
def atomic_path(final: str | os.PathLike, *, record: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``final``; rename it to ``final`` only if the block succeeds.

    With ``record``, a file written into a folder spherofuse made is added to that folder's marker, and a
    missing parent folder made inside such a folder gets its own marker.

    Examples
    --------
    >>> with atomic_path("out/table.csv") as tmp:       # doctest: +SKIP
    ...     df.to_csv(tmp)
    """
    final = Path(final)
    if record and not final.parent.exists() and marker_of(final.parent.parent) is not None:
        # a sub-folder of a folder spherofuse made (a measure's overlays/): marked too, so that its entries are
        # listed and ``force`` removes only those, never a file the user put beside them
        final.parent.mkdir(parents=True, exist_ok=True)
        write_marker(final.parent)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".{final.name}.partial")
    try:
        yield tmp
        os.replace(tmp, final)
        if record:
            record_outputs(final.parent, [final.name])
    finally:
        with contextlib.suppress(OSError):
            if tmp.is_dir():
                shutil.rmtree(tmp, ignore_errors=True)
            elif tmp.exists():
                tmp.unlink()
