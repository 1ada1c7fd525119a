"""Compact paving results: the JSON envelope, with the box arrays in an NPZ side file.

A fine paving holds millions of numbers; as JSON text they take ~22 bytes each, minutes
to write and to parse. The compact form keeps the result one JSON envelope
(:mod:`robustpiezo.results`: kind, parameters, tolerances, spec, claims, counts, volumes,
hash), small and readable, and moves every box array of the payload into one side file
next to it, ``NAME.boxes.npz`` for ``NAME.json``. Why a side file and not one NPZ
holding everything: ``robustpiezo verify NAME.json`` and every reader of the envelope
stay as they are (the claims and the spec are text a person can read), and the arrays
are binary float64, exactly the floats of the paving, read without parsing.

The side file
-------------
A zip archive (numpy's NPZ: ``numpy.load`` opens it, ``allow_pickle=False``), its
members deflated at level 1 (measured on the fine paving of the README: 24.2 MB of
arrays become 9.9 MB for about 1 s of compression; level 6 gives 9.0 MB for 2.6 s),
holding

* ``robustpiezo.json``: ``{"format": "robustpiezo-side-file", "format_version": 1}``;
* one ``KEY.npy`` per array (``numpy.lib.format`` version 1.0, dtype ``<f8``, C order)
  for each payload field ``KEY`` whose value in the envelope is a *reference*::

      "inside": {"side_file": "out.boxes.npz", "shape": [118158, 2, 2],
                 "dtype": "float64", "sha256": "..."}

``sha256`` is the SHA-256 of the array's data: its little-endian float64 values in C
order (the ``.npy`` member after its header). The envelope's own ``sha256`` covers the
references, so it covers the side file's content; a side file whose data does not give
the recorded digests is REJECTED by ``verify`` (as a modified JSON is), and a forger who
recomputes the documented digests and hash is caught, as in the JSON form, by the
claims and the coverage that ``verify`` re-proves. Box arrays are finite with
``lo <= hi``; ``inside_margin`` may hold ``inf`` (the JSON form writes ``null``); NaN is
refused everywhere. The side file's name is a plain file name in the JSON's directory.

Writing is streamed (each array goes to the file in pieces, with a progress line) and
all-or-none with the JSON (:func:`robustpiezo.files.transaction`: both files or none).

The inline form, streamed
-------------------------
A result with its boxes inline (``--json -`` on stdout, ``--json FILE --json-boxes
inline``) is one JSON text of ~22 bytes per number; :func:`write_inline` writes it in
pieces of :data:`INLINE_ROWS` rows as the boxes are encoded, never holding the text or
the arrays as Python lists, with the same bytes as ``json.dumps`` of the whole envelope
(``sort_keys=True``, the given ``indent``) and the same content hash
(:func:`robustpiezo.results.content_hash`). A side file cannot go to stdout:
``design --json - --json-boxes side`` is refused (exit 2) and stdout is always inline.

``robustpiezo verify`` reads such a text piece by piece (:func:`read_inline`): the
envelope as ``json.loads`` reads it, each box array of the payload parsed a run of rows
at a time into one float64 array (:class:`robustpiezo.results.InlineArray`), so it holds
the arrays (8 bytes a number) and a piece of :data:`READ_PIECE` bytes, not the text and
its lists (about 16 times the arrays under tracemalloc). The numbers are the text's
exactly (each float literal converted by ``float`` as ``json.loads`` converts it;
float64 holds it; the writer's ``repr`` of a float64 reads back as that float), and the
content hash is computed over the same canonical text as for the lists. A file not laid
out so is read whole, as before, which refuses what is malformed with its own message.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import secrets
import stat
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

from ..errors import RobustPiezoError

__all__ = [
    "ARRAY_FIELDS",
    "SIDE_FORMAT",
    "SIDE_THRESHOLD",
    "SideFile",
    "SideFileError",
    "array_digest",
    "has_side_file",
    "read_inline",
    "read_side_file",
    "side_file_path",
    "side_references",
    "write_inline",
    "write_side_file",
]

SIDE_FORMAT = "robustpiezo-side-file"
SIDE_VERSION = 1
#: ``--json-boxes auto``: a side file when the paving's box arrays hold more numbers than
#: this (as JSON text about 11 MB; written inline it costs about 1 s per 2 MB).
SIDE_THRESHOLD = 500_000
_MARKER = "robustpiezo.json"
#: rows of a box array encoded at a time by :func:`write_inline` (~0.4 MB of 2-D boxes as text)
INLINE_ROWS = 4096
_PIECE = 1 << 22  # bytes written or hashed at a time
#: the payload fields that may live in the side file (``outside_proof_i``: any i)
ARRAY_FIELDS = ("inside", "boundary", "outside", "nominal_inside", "nominal_boundary", "inside_margin")
_PROOF = re.compile(r"outside_proof_\d{1,4}")
_REF_KEYS = {"side_file", "shape", "dtype", "sha256"}
_HEX = re.compile(r"[0-9a-f]{64}")


class SideFileError(RobustPiezoError, ValueError):
    """A side file that cannot be read as the one the envelope names (exit 2)."""


def _is_array_field(key: str) -> bool:
    return key in ARRAY_FIELDS or bool(_PROOF.fullmatch(key))


def side_file_path(json_path: str | os.PathLike[str]) -> Path:
    """The side file of ``json_path``: ``out.json`` -> ``out.boxes.npz`` (same directory).

    A symbolic link is followed (the JSON is written through it, see
    :func:`robustpiezo.files.check_output`): the side file goes next to the file the
    link names, where ``verify`` looks for it whichever path it is given."""
    p = Path(os.path.realpath(json_path)) if os.path.islink(json_path) else Path(json_path)
    if not p.name or p.name in (".", ".."):
        raise ValueError(f"{os.fspath(json_path)!r}: not a file name (the side file is named after the JSON)")
    stem = p.name[: -len(".json")] if p.name.lower().endswith(".json") and len(p.name) > 5 else p.name
    return p.with_name(stem + ".boxes.npz")


def _data(arr: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(arr, dtype="<f8")


def array_digest(arr: np.ndarray) -> str:
    """SHA-256 (hex) of an array's little-endian float64 values in C order."""
    h = hashlib.sha256()
    flat = _data(arr).reshape(-1).view(np.uint8)
    for i in range(0, flat.size, _PIECE):
        h.update(flat[i : i + _PIECE])
    return h.hexdigest()


def side_references(arrays: Mapping[str, np.ndarray], name: str) -> dict[str, dict[str, Any]]:
    """The envelope's reference to each array (module docstring); ``name``: the side file's."""
    refs = {}
    for key, arr in arrays.items():
        if not _is_array_field(key):
            raise ValueError(f"side file: {key!r} is not a box-array field of a paving payload")
        a = _data(arr)
        if np.isnan(a).any():
            raise ValueError(f"side file: payload.{key} holds NaN; a result stores no NaN")
        refs[key] = {"side_file": name, "shape": list(a.shape), "dtype": "float64", "sha256": array_digest(a)}
    return refs


def write_side_file(
    path: str | os.PathLike[str],
    arrays: Mapping[str, np.ndarray],
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write ``arrays`` as the side file ``path`` (atomic; inside a transaction at its
    end), piece by piece; ``progress(bytes_done, bytes_total)`` after each piece."""
    from ..files import write_stream

    data = {k: _data(a) for k, a in arrays.items()}
    total = sum(a.nbytes for a in data.values())

    def write(fh: IO[bytes]) -> None:
        done = 0
        with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1, allowZip64=True) as zf:
            zf.writestr(_MARKER, json.dumps({"format": SIDE_FORMAT, "format_version": SIDE_VERSION}))
            for key, a in data.items():
                with zf.open(key + ".npy", "w", force_zip64=True) as member:
                    np.lib.format.write_array_header_1_0(member, np.lib.format.header_data_from_array_1_0(a))
                    flat = a.reshape(-1).view(np.uint8)
                    for i in range(0, flat.size, _PIECE):
                        member.write(flat[i : i + _PIECE].tobytes())
                        done += min(_PIECE, flat.size - i)
                        if progress is not None:
                            progress(done, total)
        if progress is not None and total == 0:
            progress(0, 0)

    return write_stream(path, write)


def has_side_file(result: Mapping[str, Any]) -> bool:
    """Whether a result's payload keeps arrays in a side file."""
    payload = result.get("payload")
    return isinstance(payload, dict) and any(
        isinstance(v, dict) and "side_file" in v for k, v in payload.items() if isinstance(k, str)
    )


class SideFile:
    """The arrays read from a result's side file, and the fields whose data do not give
    the recorded digest (``mismatched``: the side file was modified after it was written)."""

    def __init__(self, path: Path, arrays: dict[str, np.ndarray], mismatched: list[str]) -> None:
        self.path, self.arrays, self.mismatched = path, arrays, mismatched


def _references(result: Mapping[str, Any], where: str) -> tuple[str, dict[str, dict[str, Any]]]:
    """The checked references of the payload: (side file name, field -> reference)."""
    payload = result.get("payload") if isinstance(result.get("payload"), dict) else {}
    refs = {k: v for k, v in payload.items() if isinstance(v, dict) and "side_file" in v}
    names = set()
    for key, ref in refs.items():
        w = f"{where}.payload.{key}"
        if not _is_array_field(key):
            raise SideFileError(f"{w}: only box arrays may be in a side file")
        if set(ref) != _REF_KEYS:
            raise SideFileError(f"{w}: a side-file reference has the keys {sorted(_REF_KEYS)}, got {sorted(ref)}")
        name, shape, dtype, digest = ref["side_file"], ref["shape"], ref["dtype"], ref["sha256"]
        if not isinstance(name, str) or not name or os.path.basename(name) != name or name in (".", ".."):
            raise SideFileError(f"{w}.side_file = {name!r}: must be a plain file name (in the JSON's directory)")
        ndim = 1 if key == "inside_margin" else 3
        if (
            not isinstance(shape, list)
            or len(shape) != ndim
            or not all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n < 2**40 for n in shape)
            or (ndim == 3 and shape[2] != 2)
        ):
            want = "[n]" if ndim == 1 else "[n, variables, 2]"
            raise SideFileError(f"{w}.shape = {shape!r}: must be {want} (non-negative integers)")
        if dtype != "float64":
            raise SideFileError(f"{w}.dtype = {dtype!r}: must be 'float64'")
        if not isinstance(digest, str) or not _HEX.fullmatch(digest):
            raise SideFileError(f"{w}.sha256 = {digest!r}: must be 64 lowercase hex digits")
        names.add(name)
    if len(names) > 1:
        raise SideFileError(f"{where}.payload: arrays in several side files {sorted(names)}; a result has one")
    return (names.pop() if names else ""), refs


def read_side_file(
    result: Mapping[str, Any], json_path: str | os.PathLike[str], max_bytes: int | None = None
) -> SideFile | None:
    """The side file of ``result`` (read from ``json_path``'s directory), its arrays
    checked against the references; None when the result has none.

    Raises :class:`SideFileError` naming the file and the field for a missing, truncated
    or foreign side file, a missing array, a shape or dtype other than the reference's,
    NaN (or, in a box array, inf or ``lo > hi``). Data that do not give the recorded
    digest are returned and listed in ``mismatched`` (REJECTED by ``verify``)."""
    where = os.fspath(json_path)
    name, refs = _references(result, where)
    if not refs:
        return None
    path = Path(os.path.realpath(json_path)).parent / name  # next to the JSON itself (a link followed)
    shown = os.fspath(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise SideFileError(f"{shown}: side file not found (payload.{next(iter(refs))} of {where} is in it)") from None
    except OSError as exc:
        raise SideFileError(f"{shown}: side file cannot be read ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        raise SideFileError(f"{shown}: side file is not a regular file")
    if max_bytes is not None and st.st_size > max_bytes:
        raise SideFileError(f"{shown}: {st.st_size} bytes, more than the {max_bytes} a result may have (--max-bytes)")
    _check_declared_memory(refs, shown)
    arrays: dict[str, np.ndarray] = {}
    mismatched: list[str] = []
    try:
        with zipfile.ZipFile(path) as zf:
            _check_marker(zf, shown)
            for key, ref in refs.items():
                a, digest = _read_array(zf, key, ref, shown, st.st_size)
                _check_values(a, key, shown)
                arrays[key] = a
                if digest != ref["sha256"]:
                    mismatched.append(key)
    except zipfile.BadZipFile as exc:
        raise SideFileError(f"{shown}: not a side file (truncated, or not an NPZ archive: {exc})") from None
    except (OSError, EOFError, zipfile.LargeZipFile) as exc:
        raise SideFileError(f"{shown}: side file cannot be read (truncated?): {exc}") from None
    return SideFile(path, arrays, mismatched)


def _check_declared_memory(refs: Mapping[str, Mapping[str, Any]], shown: str) -> None:
    """Refuse, before anything is allocated, arrays whose declared sizes (8 bytes per number
    of each reference's ``shape``, all of which ``verify`` holds at once) add up to more
    than :func:`robustpiezo.inputs.memory_budget` (``inputs.MEMORY_BUDGET_BYTES``, or half
    the free memory if less). Deflate lets a small file declare and really hold about
    1032 times its size (a genuine bomb): the file's size alone does not bound the memory."""
    from ..inputs import memory_budget

    budget = memory_budget()
    total = 0
    for key, ref in refs.items():
        size = 8 * int(np.prod(ref["shape"], dtype=object))  # exact: no int64 overflow
        total += size
        if total > budget:
            raise SideFileError(
                f"{shown}: array {key!r} declares shape {list(ref['shape'])} ({size} bytes; {total} bytes with the"
                f" arrays before it), beyond the memory budget of {budget} bytes (inputs.MEMORY_BUDGET_BYTES,"
                " or half the free memory if less): refused before reading"
            )


def _check_marker(zf: zipfile.ZipFile, shown: str) -> None:
    try:
        info = zf.getinfo(_MARKER)
    except KeyError:
        raise SideFileError(f"{shown}: not a robustpiezo side file (no {_MARKER} member): a foreign archive") from None
    if info.file_size > 4096:
        raise SideFileError(f"{shown}: {_MARKER}: {info.file_size} bytes, not a side-file marker")

    def unique(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        # a repeated key is read differently by different JSON readers: refused
        if len({k for k, _ in pairs}) != len(pairs):
            raise SideFileError(f"{shown}: {_MARKER}: a key is repeated in one object; not a side-file marker")
        return dict(pairs)

    try:
        marker = json.loads(zf.read(info), object_pairs_hook=unique)
    except SideFileError:
        raise
    except (ValueError, UnicodeDecodeError, RecursionError):  # 4 kB of "[" nest too deep for json
        raise SideFileError(f"{shown}: {_MARKER}: not JSON; not a robustpiezo side file") from None
    if not isinstance(marker, dict) or marker.get("format") != SIDE_FORMAT:
        raise SideFileError(f"{shown}: {_MARKER}: format is not {SIDE_FORMAT!r}; a foreign archive")
    if marker.get("format_version") != SIDE_VERSION:
        version = marker.get("format_version")
        raise SideFileError(f"{shown}: {_MARKER}: format_version = {version!r}; this robustpiezo reads {SIDE_VERSION}")


#: Deflate's largest compression ratio (a run of equal bytes: 258 bytes per 2-bit code
#: pair, about 1032:1); a member whose compressed size times this cannot hold its data is short
_DEFLATE_MAX_RATIO = 1032


def _read_array(
    zf: zipfile.ZipFile, key: str, ref: Mapping[str, Any], shown: str, disk_bytes: int
) -> tuple[np.ndarray, str]:
    """The member ``key.npy``, its header checked against ``ref`` before any data is read.

    The data buffer is allocated only once the member's sizes can hold it: its declared
    size covers the shape, and its compressed size (at most the file's ``disk_bytes``)
    can expand to it. So a small file whose header declares a huge shape is refused
    before any memory is taken (and :func:`_check_declared_memory` has bounded the
    declared sizes by the memory budget). The data are decompressed piece by piece into
    that one buffer: ``zipfile`` inflates at most the bytes asked for per read (and never
    past the member's declared size), the loop asks for at most the array's ``nbytes``,
    and one byte more is an error; so the bytes produced never exceed the declared size."""
    field = f"{shown}: array {key!r}"
    try:
        info = zf.getinfo(key + ".npy")
    except KeyError:
        raise SideFileError(f"{field}: missing (the envelope's payload.{key} refers to it)") from None
    shape = tuple(ref["shape"])
    nbytes = 8 * int(np.prod(shape, dtype=np.int64))
    if info.file_size > nbytes + 65536 + 16:  # header (< 64 kB) + data: no more is read
        raise SideFileError(f"{field}: {info.file_size} bytes, more than an array of shape {list(shape)} needs")
    with zf.open(info) as fh:
        try:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                hshape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            elif version == (2, 0):
                hshape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
            else:
                raise ValueError(f"npy format version {version}")
        except ValueError as exc:
            raise SideFileError(f"{field}: not a .npy array ({exc})") from None
        if dtype != np.dtype("<f8"):
            raise SideFileError(f"{field}: dtype {dtype}, expected float64 (little-endian)")
        if tuple(hshape) != shape:
            raise SideFileError(f"{field}: shape {list(hshape)}, the envelope records {list(shape)}")
        if fortran and len(shape) > 1:
            raise SideFileError(f"{field}: Fortran order; a side file holds C-order arrays")
        can_hold = min(info.compress_size, disk_bytes) * (
            1 if info.compress_type == zipfile.ZIP_STORED else _DEFLATE_MAX_RATIO
        )
        if info.file_size < nbytes or can_hold < nbytes:
            raise SideFileError(
                f"{field}: truncated: the member holds {min(info.file_size, can_hold)} bytes at most,"
                f" an array of shape {list(shape)} needs {nbytes}"
            )
        h = hashlib.sha256()
        buf = bytearray(nbytes)
        view = memoryview(buf)
        got = 0
        while got < nbytes:
            piece = fh.read(min(_PIECE, nbytes - got))
            if not piece:
                raise SideFileError(f"{field}: truncated ({got} of {nbytes} data bytes)")
            view[got : got + len(piece)] = piece
            h.update(piece)
            got += len(piece)
        if fh.read(1):
            raise SideFileError(f"{field}: data beyond the {nbytes} bytes of shape {list(shape)}")
    return np.frombuffer(buf, dtype="<f8").reshape(shape), h.hexdigest()


def _check_values(a: np.ndarray, key: str, shown: str) -> None:
    field = f"{shown}: array {key!r}"
    if np.isnan(a).any():
        row = int(np.flatnonzero(np.isnan(a).reshape(a.shape[0], -1).any(axis=1))[0])
        raise SideFileError(f"{field}: holds NaN (row {row}); a result stores no NaN")
    if key == "inside_margin":
        return
    if not np.isfinite(a).all():
        raise SideFileError(f"{field}: holds inf; a box is finite")
    if a.size and (a[:, :, 0] > a[:, :, 1]).any():
        row = int(np.flatnonzero((a[:, :, 0] > a[:, :, 1]).any(axis=1))[0])
        raise SideFileError(f"{field}: box {row} has lo > hi")


# ---------------------------------------------------------------------------------
# the inline form, streamed
# ---------------------------------------------------------------------------------


def _json_rows(rows: np.ndarray, key: str) -> list[Any]:
    """Rows of an array as the JSON values the inline form stores: a float is itself
    (``repr``, exact), ``inf`` the string ``"inf"`` (:func:`robustpiezo.results.jsonable`)
    except in ``inside_margin``, where a margin without bound is ``null``."""
    if key == "inside_margin":
        return [m if math.isfinite(m) else None for m in rows.tolist()]
    if np.isfinite(rows).all():
        return rows.tolist()
    from ..results import jsonable

    return jsonable(rows.tolist(), f"payload.{key}")


def _list_text(indent: int | None, pad: str) -> tuple[str, str, str]:
    """(opening, item separator, closing) of a non-empty JSON list as ``json.dumps``
    writes it at the indentation ``pad`` of its key's line."""
    if indent is None:
        return "[", ", ", "]"
    return "[\n", ",\n", "\n" + pad + "]"


def write_inline(
    write: Callable[[str], Any],
    envelope: Mapping[str, Any],
    arrays: Mapping[str, np.ndarray],
    *,
    indent: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> str:
    """Write the result ``envelope`` with ``arrays`` as JSON lists in its payload, piece
    by piece through ``write(text)``; returns the content hash written as its ``sha256``.

    ``envelope``: a result (:func:`robustpiezo.results.make_result`) whose payload holds
    none of ``arrays``' fields; its ``sha256``, if any, is replaced. The text is the same
    as ``json.dumps(full, sort_keys=True, allow_nan=False, indent=indent)`` of the full
    envelope (the arrays as lists, ``inside_margin``'s infinities as ``null``), and the
    hash the same as ``content_hash(full)``: the envelope without the arrays is dumped
    once, both ways, with a unique placeholder string where each array goes, and each
    array is encoded in chunks of :data:`INLINE_ROWS` rows into both texts where its
    placeholder stood. Why the pieces join to the whole text: ``json.dumps`` writes a
    list as its items joined by the item separator (``", "``; ``",\\n"`` and the
    indentation of the list's depth with ``indent``), and a chunk's items are the
    list's items. ``sha256`` sorts after ``payload``, so the hash is complete before it
    is written. NaN is refused (``ValueError`` naming the field) before the first byte;
    ``progress(rows_done, rows_total)`` after each chunk."""
    data = {k: np.asarray(a) for k, a in arrays.items()}
    payload = dict(envelope["payload"])
    clash = sorted(set(payload) & set(data))
    if clash:
        raise ValueError(f"write_inline: payload already holds {clash}")
    for key, a in data.items():
        if a.dtype.kind == "f" and np.isnan(a).any():
            raise ValueError(f"payload.{key} holds NaN; a result stores no NaN")
    tag = secrets.token_hex(16)  # a placeholder no result text holds by chance
    token = {key: f"@robustpiezo-inline-{tag}-{key}@" for key in data}
    sha_token = f"@robustpiezo-inline-{tag}-sha256@"
    payload.update(token)
    skeleton = {k: v for k, v in envelope.items() if k != "sha256"}
    skeleton["payload"] = payload
    canonical = json.dumps(skeleton, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    shown = json.dumps({**skeleton, "sha256": sha_token}, sort_keys=True, allow_nan=False, indent=indent)
    pattern = re.compile('"@robustpiezo-inline-' + tag + r'-(\w+)@"')
    canon_parts, shown_parts = pattern.split(canonical), pattern.split(shown)
    # [text, key, text, key, ...]: each array once, in the same order in both texts, then sha256
    canon_keys, shown_keys = canon_parts[1::2], shown_parts[1::2]
    if sorted(canon_keys) != sorted(data) or shown_keys != [*canon_keys, "sha256"]:
        raise ValueError("write_inline: the arrays must sit before sha256 in the envelope, each once")
    h = hashlib.sha256()
    total = sum(int(a.shape[0]) for a in data.values())
    done = 0
    for i, key in enumerate(canon_keys):
        before, canon_before = shown_parts[2 * i], canon_parts[2 * i]
        write(before)
        h.update(canon_before.encode())
        line = before[before.rfind("\n") + 1 :]
        pad = " " * (len(line) - len(line.lstrip(" ")))  # the indentation of the key's line
        a = data[key]
        if a.shape[0] == 0:
            write("[]")
            h.update(b"[]")
            continue
        opening, sep, closing = _list_text(indent, pad)
        write(opening)
        h.update(b"[")
        for start in range(0, a.shape[0], INLINE_ROWS):
            rows = _json_rows(a[start : start + INLINE_ROWS], key)
            if indent is None:
                text = json.dumps(rows, allow_nan=False)[1:-1]
            else:  # "[\n" + items + "\n]" at depth 0, moved to the list's depth
                inner = json.dumps(rows, allow_nan=False, indent=indent)[2:-2]
                text = pad + inner.replace("\n", "\n" + pad)
            canon = json.dumps(rows, separators=(",", ":"), ensure_ascii=True, allow_nan=False)[1:-1]
            if start:
                write(sep)
                h.update(b",")
            write(text)
            h.update(canon.encode())
            done += len(rows)
            if progress is not None:
                progress(done, total)
        write(closing)
        h.update(b"]")
    h.update(canon_parts[-1].encode())
    digest = h.hexdigest()
    write(shown_parts[-3] + json.dumps(digest) + shown_parts[-1])
    if progress is not None and total == 0:
        progress(0, 0)
    return digest


# ---------------------------------------------------------------------------------
# the inline form, read piece by piece
# ---------------------------------------------------------------------------------

#: bytes read from an inline result at a time by :func:`read_inline` (a piece costs about
#: 16 times its size while it is scanned and parsed: depths, its rows as lists)
READ_PIECE = 1 << 18
#: the deepest nesting read piece by piece inside a box array (write_inline's is 3)
_MAX_BOX_DEPTH = 64
_WS = re.compile(rb"[ \t\n\r]*")  # JSON's whitespace
#: the bytes a box array's text may hold to be read piece by piece: brackets, commas,
#: JSON whitespace and the characters of a float literal (``inside_margin``: and ``null``)
_BOX_TEXT = re.compile(rb"[\[\],0-9.eE+\- \t\n\r]*")
_MARGIN_TEXT = re.compile(rb"[\[\],0-9.eE+\- \t\n\rnul]*")
_OPEN, _CLOSE, _COMMA = ord("["), ord("]"), ord(",")
_NUMBER_CHARS = "0123456789.eE+-"


class _NotStreamedError(Exception):
    """The text is not laid out as :func:`write_inline` writes it: the whole-text reader decides."""


def _not_streamed(*_: Any) -> Any:
    raise _NotStreamedError


def _pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
    out = dict(items)
    if len(out) != len(items):
        raise _NotStreamedError  # a key twice: refused by the whole-text reader, with its message
    return out


class _Text:
    """The file's bytes from ``pos`` on, read in pieces of :data:`READ_PIECE` (ASCII only:
    :func:`write_inline` writes ``json.dumps``' ASCII text)."""

    def __init__(self, fh: IO[bytes]) -> None:
        self.fh, self.buf, self.pos, self.eof = fh, b"", 0, False

    def more(self, at_least: int = 0) -> bool:
        """Read one more piece (at least ``at_least`` bytes), dropping what was consumed."""
        if self.eof:
            return False
        data = self.fh.read(max(READ_PIECE, at_least))
        if not data:
            self.eof = True
            return False
        if not data.isascii():
            raise _NotStreamedError
        self.buf = self.buf[self.pos :] + data
        self.pos = 0
        return True

    def peek(self) -> int:
        """The next byte after whitespace (which is consumed), -1 at the end of the file."""
        while True:
            self.pos = _WS.match(self.buf, self.pos).end()  # type: ignore[union-attr]
            if self.pos < len(self.buf):
                return self.buf[self.pos]
            if not self.more():
                return -1

    def expect(self, byte: int) -> None:
        if self.peek() != byte:
            raise _NotStreamedError
        self.pos += 1

    def value(self, decoder: json.JSONDecoder) -> Any:
        """One JSON value (not a box array), decoded as the whole-text reader decodes it.
        A value may go on past the bytes held (``1.5e-05`` cut after ``1.5e`` decodes as
        1.5): one not followed by a byte held that ends a number is decoded again with
        more bytes, twice as many each time."""
        self.peek()
        while True:
            text = self.buf[self.pos :].decode("ascii")
            try:
                obj, end = decoder.raw_decode(text)
            except json.JSONDecodeError:
                obj, end = None, -1
            except RecursionError:
                raise _NotStreamedError from None
            if 0 <= end < len(text) and text[end] not in _NUMBER_CHARS:
                self.pos += end
                return obj
            if not self.more(len(text)):
                if end < 0:
                    raise _NotStreamedError
                self.pos += end
                return obj


#: a piece with a literal that may overflow to inf or underflow to 0 (a 3-digit exponent, a
#: long run of zeros): its numbers are read by :func:`_streamed_float`, one by one
_EXTREME = re.compile(rb"[eE][+-]?\d{3}|0{300}")


def _streamed_float(text: str) -> float:
    """``parse_float`` of the streamed envelope: a literal no float holds (1e400, 1e-400) is
    left to the whole-text reader, which refuses it naming it."""
    from ..results import float_literal_misread

    x = float(text)
    if float_literal_misread(text, x) is not None:
        raise _NotStreamedError
    return x


def _rows(seg: bytes, margin: bool) -> list[Any]:
    """The rows of one piece of a box array's text (the items between two of its top-level
    commas), as ``json.loads`` reads them; anything but float literals (and ``null`` in
    ``inside_margin``) is left to the whole-text reader."""
    if not (_MARGIN_TEXT if margin else _BOX_TEXT).fullmatch(seg):
        raise _NotStreamedError  # a string, an object, NaN, Infinity, true, ...: not what write_inline writes
    # a literal that may not fit a float (rare: a 3-digit exponent) is checked one by one
    extreme = {"parse_float": _streamed_float} if _EXTREME.search(seg) else {}
    try:
        return json.loads(b"[" + seg + b"]", parse_int=_not_streamed, parse_constant=_not_streamed, **extreme)
    except (ValueError, RecursionError):
        raise _NotStreamedError from None


def _box_piece(rows: list[Any], d: int | None) -> np.ndarray:
    """``rows`` as a float64 ``(k, d, 2)`` array of finite ``[lo, hi]`` boxes (the checks of
    :func:`robustpiezo.results.payload_boxes`, here per piece), else :class:`_NotStreamedError`."""
    try:
        a = np.asarray(rows, dtype=np.float64)
    except (ValueError, TypeError, OverflowError):
        raise _NotStreamedError from None
    if a.ndim != 3 or a.shape[2] != 2 or (d is not None and a.shape[1] != d):
        raise _NotStreamedError
    if not np.isfinite(a).all() or (a[:, :, 0] > a[:, :, 1]).any():
        raise _NotStreamedError
    return a


def _margin_piece(rows: list[Any]) -> np.ndarray:
    """``inside_margin``'s items: finite floats, or ``null`` (read as ``inf``)."""
    if not all(m is None or (type(m) is float and math.isfinite(m)) for m in rows):
        raise _NotStreamedError  # e.g. 1e999 (inf: no canonical text) or a nested list
    return np.array([math.inf if m is None else m for m in rows], dtype=np.float64)


class _Budget:
    """The bytes of float64 held so far against :func:`robustpiezo.inputs.memory_budget`."""

    def __init__(self, shown: str) -> None:
        from ..inputs import memory_budget

        self.shown, self.limit, self.held = shown, memory_budget(), 0

    def take(self, key: str, nbytes: int) -> None:
        self.held += nbytes
        if self.held > self.limit:
            from ..results import ResultError

            raise ResultError(
                f"{self.shown}: payload.{key}: the box arrays read so far hold {self.held} bytes as float64, beyond"
                f" the memory budget of {self.limit} bytes (inputs.MEMORY_BUDGET_BYTES, or half the free memory if"
                " less): refused"
            )


def _array(t: _Text, key: str, budget: _Budget) -> np.ndarray:
    """The box array whose ``[`` is the next byte of ``t``, read piece by piece.

    Where its text ends and where its rows part, without parsing: the depth of each byte
    (``[`` +1, ``]`` -1, counted with numpy over each piece read) ends at 0 after the
    closing bracket, and a comma at depth 1 separates two rows. Counting brackets is exact
    as long as no string holds one; a piece is parsed only once :func:`_rows` has found
    it holds no string (no ``"``), so a miscounted end is never taken. Each run of rows
    between such commas is parsed by ``json.loads`` (the array's items are the items of
    its runs, in order: a JSON list is its items joined by commas) into a float64 piece;
    an empty run (``[1.0,,2.0]``) is left to the whole-text reader."""
    margin = key == "inside_margin"
    t.expect(_OPEN)
    depth, scanned = 1, t.pos  # the depth after the byte before ``scanned``
    pieces: list[np.ndarray] = []
    d: int | None = None

    def run(seg: bytes, last: bool) -> None:
        nonlocal d
        rows = _rows(seg, margin)
        if not rows:
            if last and not pieces:
                return  # the empty array []
            raise _NotStreamedError
        a = _margin_piece(rows) if margin else _box_piece(rows, d)
        d = None if margin else a.shape[1]
        budget.take(key, a.nbytes)
        pieces.append(a)

    while True:
        view = np.frombuffer(t.buf, dtype=np.uint8)[scanned:]
        step = (view == _OPEN).astype(np.int32) - (view == _CLOSE)
        level = np.cumsum(step, dtype=np.int32)  # |level| <= the piece's size: no overflow
        level += depth
        ends = np.flatnonzero(level == 0)
        stop = int(ends[0]) if ends.size else view.size
        if ends.size:  # the rest of the array is one run
            run(t.buf[t.pos : scanned + stop], True)
            t.pos = scanned + stop + 1
            break
        commas = np.flatnonzero((view == _COMMA) & (level == 1))
        if commas.size:
            cut = scanned + int(commas[-1])
            run(t.buf[t.pos : cut], False)
            t.pos = cut + 1
        depth = int(level[-1]) if view.size else depth
        if depth > _MAX_BOX_DEPTH:
            raise _NotStreamedError  # not a box array (the whole-text reader says what it is)
        consumed = t.pos
        scanned = len(t.buf)
        if not t.more():
            raise _NotStreamedError  # the file ends inside the array (truncated)
        scanned -= consumed  # ``more`` dropped the consumed bytes
    if not pieces:
        return np.zeros(0) if margin else np.zeros((0, 0, 2))
    return pieces[0] if len(pieces) == 1 else np.concatenate(pieces)


def read_inline(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """A paving result with its boxes inline (the text :func:`write_inline` writes), read
    piece by piece: each box array of the payload becomes a float64
    :class:`robustpiezo.results.InlineArray` (the same numbers, and the same content
    hash, as the lists ``json.loads`` of the whole text gives), the rest of the envelope
    as ``json.loads`` reads it. Holds at most a few pieces of text (:data:`READ_PIECE`
    bytes; a piece's rows as lists while it is converted) besides the arrays themselves.

    Returns None, having kept nothing, for a file not laid out so (not ASCII, not one JSON
    object, not a paving result, a key twice, a number in a box array that is not a float
    literal or not finite, a box of another shape or with ``lo > hi``, a string in a box
    array, truncated, ...): the caller reads it whole, which refuses what is malformed
    with its own message (``robustpiezo.results.load_result``), so the streamed reading
    accepts nothing the whole-text reading would refuse and changes no verdict.
    Raises ``ResultError`` when the arrays would hold more than the memory budget."""
    from ..results import FORMAT_VERSION, InlineArray, _parse_int

    decoder = json.JSONDecoder(
        parse_int=_parse_int, parse_float=_streamed_float, parse_constant=_not_streamed, object_pairs_hook=_pairs
    )
    budget = _Budget(os.fspath(path))
    try:
        with open(path, "rb") as fh:
            t = _Text(fh)
            top = _object(t, decoder, budget, None)
            if t.peek() != -1:
                raise _NotStreamedError  # more after the object
    except _NotStreamedError:
        return None
    if top.get("kind") != "paving" or top.get("format_version") != FORMAT_VERSION:
        return None
    payload = top.get("payload")
    if isinstance(payload, dict):
        for key, v in payload.items():
            if isinstance(v, np.ndarray):
                payload[key] = InlineArray(key, v)
    return top


def _object(t: _Text, decoder: json.JSONDecoder, budget: _Budget, parent: dict[str, Any] | None) -> dict[str, Any]:
    """The envelope (``parent`` None) or its payload object, its box arrays as numpy arrays."""
    t.expect(ord("{"))
    out: dict[str, Any] = {}
    if t.peek() == ord("}"):
        t.pos += 1
        return out
    while True:
        key = t.value(decoder)
        if not isinstance(key, str) or key in out:
            raise _NotStreamedError
        t.expect(ord(":"))
        if parent is None and key == "payload" and t.peek() == ord("{"):
            if out.get("kind") != "paving":
                raise _NotStreamedError  # write_inline's sorted keys put kind first; another kind is small
            out[key] = _object(t, decoder, budget, out)
        elif parent is not None and _is_array_field(key) and t.peek() == _OPEN:
            out[key] = _array(t, key, budget)
        else:
            out[key] = t.value(decoder)
        c = t.peek()
        t.pos += 1
        if c == ord("}"):
            return out
        if c != _COMMA:
            raise _NotStreamedError
