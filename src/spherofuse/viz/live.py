"""Reading a trajectory that a running ``spherofuse run`` still holds open for writing.

HDF5 files carry "file consistency flags" in their superblock while a writer has them open; with a version 3
superblock (``libver="latest"``) the library then refuses every other open ("file is already open for
write") unless the writer used SWMR mode.  The viewer only needs the frames flushed so far, so
:func:`snapshot` copies the file and clears those flags in the copy's superblock (what ``h5clear -s``
does), recomputing the superblock checksum (Bob Jenkins' lookup3, as HDF5's ``H5_checksum_lookup3``).
A frame caught half-written is not counted: the trajectory's ``/frames/time`` is written last.
"""

from __future__ import annotations

import os
import shutil
import struct
from pathlib import Path

_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_MASK = 0xFFFFFFFF


def _rot(x: int, k: int) -> int:
    return ((x << k) | (x >> (32 - k))) & _MASK


def lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 ``hashlittle`` of ``data`` (HDF5's metadata checksum)."""
    length = len(data)
    a = b = c = (0xDEADBEEF + length + initval) & _MASK
    k = 0
    while length > 12:
        a = (a + int.from_bytes(data[k : k + 4], "little")) & _MASK
        b = (b + int.from_bytes(data[k + 4 : k + 8], "little")) & _MASK
        c = (c + int.from_bytes(data[k + 8 : k + 12], "little")) & _MASK
        a = (a - c) & _MASK
        a ^= _rot(c, 4)
        c = (c + b) & _MASK  # noqa: E702
        b = (b - a) & _MASK
        b ^= _rot(a, 6)
        a = (a + c) & _MASK  # noqa: E702
        c = (c - b) & _MASK
        c ^= _rot(b, 8)
        b = (b + a) & _MASK  # noqa: E702
        a = (a - c) & _MASK
        a ^= _rot(c, 16)
        c = (c + b) & _MASK  # noqa: E702
        b = (b - a) & _MASK
        b ^= _rot(a, 19)
        a = (a + c) & _MASK  # noqa: E702
        c = (c - b) & _MASK
        c ^= _rot(b, 4)
        b = (b + a) & _MASK  # noqa: E702
        length -= 12
        k += 12
    if length == 0:
        return c
    tail = data[k : k + length] + bytes(12 - length)
    a = (a + int.from_bytes(tail[0:4], "little")) & _MASK
    b = (b + int.from_bytes(tail[4:8], "little")) & _MASK
    c = (c + int.from_bytes(tail[8:12], "little")) & _MASK
    c ^= b
    c = (c - _rot(b, 14)) & _MASK  # noqa: E702
    a ^= c
    a = (a - _rot(c, 11)) & _MASK  # noqa: E702
    b ^= a
    b = (b - _rot(a, 25)) & _MASK  # noqa: E702
    c ^= b
    c = (c - _rot(b, 16)) & _MASK  # noqa: E702
    a ^= c
    a = (a - _rot(c, 4)) & _MASK  # noqa: E702
    b ^= a
    b = (b - _rot(a, 14)) & _MASK  # noqa: E702
    c ^= b
    c = (c - _rot(b, 24)) & _MASK  # noqa: E702
    return c


def clear_consistency_flags(path: str | os.PathLike) -> bool:
    """Zero the superblock's file-consistency flags of an HDF5 file, as ``h5clear -s`` does.

    Superblock versions 0 and 1 keep them in 4 bytes at offset 20 (no checksum); versions 2 and 3 in byte 11,
    covered by the superblock's lookup3 checksum, which is recomputed.  Returns True if a flag was cleared.
    """
    with open(path, "r+b") as fh:
        for base in (0, 512, 1024, 2048, 4096, 8192):
            fh.seek(base)
            head = fh.read(24)
            if len(head) < 24 or head[:8] != _SIGNATURE:
                continue
            version, size_off = head[8], head[9]
            if version in (0, 1):
                if head[20:24] == bytes(4):
                    return False
                fh.seek(base + 20)
                fh.write(bytes(4))
                return True
            if version not in (2, 3):
                return False
            n = 12 + 4 * size_off  # signature .. root object header address
            fh.seek(base)
            block = bytearray(fh.read(n + 4))
            if block[11] == 0:
                return False
            block[11] = 0
            block[n : n + 4] = struct.pack("<I", lookup3(bytes(block[:n])))
            fh.seek(base)
            fh.write(block)
            return True
    return False


def snapshot(src: str | os.PathLike, dest: str | os.PathLike) -> Path:
    """Copy the trajectory ``src`` (possibly open for writing elsewhere) to ``dest``, readable by h5py."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(dest.name + ".partial")
    shutil.copyfile(src, tmp)
    clear_consistency_flags(tmp)
    os.replace(tmp, dest)
    return dest
