"""Output files, written atomically: a reader sees the old file or the new one, never a part.

Every file robustpiezo writes (figures, JSON results, NPZ arrays, ``summary.json``) goes
through :func:`write_bytes`: the data goes to a temporary file in the destination's
directory (same file system, so the final rename is atomic), is flushed to disk, and
replaces the destination with ``os.replace``. On any error the temporary file is removed
and the destination is untouched.

- :func:`check_output` refuses, before any work, a path that cannot be written as a
  regular file: an empty path, a missing or read-only directory, a directory, and a
  special file (``/dev/null``, ``/dev/full``, a fifo, a socket: replacing them with a
  regular file would damage the system, and writing into them is no file). A symbolic
  link is written through: its target is replaced, the link stays.
- A write that fails (``ENOSPC``: disk full, ``EDQUOT``, ``EROFS``, ...) raises
  :class:`OutputError` naming the file.
- :func:`write_stream` writes a large file piece by piece (a paving's box arrays): the
  caller's ``write(fh)`` fills the temporary file, nothing is held in memory; inside a
  transaction it runs at the commit, like the other writes.
- :func:`transaction` groups several writes (the JSON, the figure and the NPZ of one
  command, the ten files of ``paper``): inside it the writes are only checked and
  collected; at its end every temporary file is written first, and only when all of them
  are on disk are they renamed into place (renames need no space). An error or an
  interrupt before that leaves every destination as it was and no temporary file.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import signal
import stat
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from .errors import RobustPiezoError

__all__ = [
    "OutputError",
    "check_figure_format",
    "check_output",
    "deferred_interrupt",
    "save_figure",
    "transaction",
    "write_bytes",
    "write_stream",
    "write_text",
]

#: What a write puts in its temporary file: the bytes, or a function that writes them.
_Content = bytes | Callable[[IO[bytes]], None]


class OutputError(RobustPiezoError, OSError):
    """An output path that cannot be written; the message names the file and why."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def check_output(path: str | os.PathLike[str], what: str = "output") -> Path:
    """The regular file that writing ``path`` will replace (a symlink resolved to its
    target); :class:`OutputError` naming ``what`` and the path if it cannot be written."""
    raw = os.fspath(path)
    if raw == "" or raw.endswith(os.sep):
        raise OutputError(f"{what} = {raw!r}: not a file name")
    target = Path(os.path.realpath(raw)) if os.path.islink(raw) else Path(raw)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputError(f"{what} = {raw!r}: cannot be written ({exc.strerror})") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{what} = {raw!r}: is a directory, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise OutputError(
                f"{what} = {raw!r}: is a special file (device, fifo or socket); robustpiezo writes regular files only"
            )
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise OutputError(f"{what} = {raw!r}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{what} = {raw!r}: directory {str(parent)!r} is not writable")
    return target


class _Transaction:
    def __init__(self) -> None:
        self.pending: dict[Path, tuple[str, _Content]] = {}

    def add(self, target: Path, shown: str, data: _Content) -> None:
        self.pending[target] = (shown, data)

    def commit(self) -> None:
        temps: list[tuple[str, Path, str]] = []
        try:
            for target, (shown, data) in self.pending.items():
                temps.append((_write_temporary(target, shown, data), target, shown))
            with deferred_interrupt():
                # renames only: no space needed, nothing to fail on a full disk
                for tmp, target, shown in temps:
                    _replace(tmp, target, shown)
                temps = []
        finally:
            for tmp, _, _ in temps:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp)


_local = threading.local()


@contextlib.contextmanager
def transaction() -> Iterator[None]:
    """Writes inside are checked at once, kept in memory and written together at the end
    (all of them or none); nested transactions join the outer one."""
    if getattr(_local, "current", None) is not None:
        yield
        return
    tx = _Transaction()
    _local.current = tx
    try:
        yield
    finally:
        _local.current = None
    tx.commit()


@contextlib.contextmanager
def deferred_interrupt() -> Iterator[None]:
    """Hold Ctrl-C back over a block that must not be cut (renames of a transaction, a
    paving's boxes moving from one list to another).

    A temporary SIGINT handler only records the signal (Python runs handlers between
    bytecodes, so without it KeyboardInterrupt could strike between two steps: half
    the files renamed, a box output twice); the previous handler is called after the
    block (the default one raises KeyboardInterrupt). Only the main thread can install handlers, and only it
    receives KeyboardInterrupt, so elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: hit.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if hit and callable(old):
        old(signal.SIGINT, None)
    elif hit and old == signal.SIG_DFL:
        raise KeyboardInterrupt


def _write_temporary(target: Path, shown: str, data: _Content) -> str:
    """``data`` (bytes, or a function writing them to a binary file) in a flushed temporary
    file next to ``target``; its name. Nothing left on error."""
    try:
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:
        raise OutputError(f"{shown}: cannot be written ({exc.strerror})") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            if callable(data):
                data(fh)
            else:
                fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        try:
            mode = stat.S_IMODE(os.stat(target).st_mode)  # an existing file keeps its permissions
        except FileNotFoundError:
            mode = 0o666 & ~_umask()
        os.chmod(tmp, mode)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            why = "disk full" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else exc.strerror or str(exc)
            raise OutputError(f"{shown}: not written ({why}); the previous file, if any, is unchanged") from None
        raise
    return tmp


def _replace(tmp: str, target: Path, shown: str) -> None:
    try:
        os.replace(tmp, target)
    except OSError as exc:
        raise OutputError(f"{shown}: cannot be replaced ({exc.strerror})") from None


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (checked by :func:`check_output`); returns the path.

    A new file gets the permissions a plain ``open(path, "w")`` would give (``mkstemp``
    alone would leave it readable by its owner only), an existing one keeps its own.
    Inside a :func:`transaction` the write happens at the transaction's end.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"write_bytes: data must be bytes, not {type(data).__name__}")
    target = check_output(path)
    shown = os.fspath(path)
    tx = getattr(_local, "current", None)
    if tx is not None:
        tx.add(target, shown, bytes(data))
        return Path(path)
    tmp = _write_temporary(target, shown, bytes(data))
    try:
        _replace(tmp, target, shown)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return Path(path)


def write_stream(path: str | os.PathLike[str], write: Callable[[IO[bytes]], None]) -> Path:
    """Write ``path`` atomically with ``write(fh)``, which writes the content to the binary
    file ``fh`` piece by piece (for a file too large to hold as one ``bytes``).

    As :func:`write_bytes`: the path is checked at once, the content goes to a temporary
    file that replaces ``path`` only when complete (an error or Ctrl-C inside ``write``
    leaves the destination untouched and no temporary file). Inside a
    :func:`transaction`, ``write`` runs at the commit, in the order of the writes.
    """
    if not callable(write):
        raise TypeError(f"write_stream: write must be a function of a binary file, not {type(write).__name__}")
    target = check_output(path)
    shown = os.fspath(path)
    tx = getattr(_local, "current", None)
    if tx is not None:
        tx.add(target, shown, write)
        return Path(path)
    tmp = _write_temporary(target, shown, write)
    try:
        _replace(tmp, target, shown)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


def save_figure(fig: Any, path: str | os.PathLike[str], **savefig_kwargs: Any) -> Path:
    """Render a matplotlib figure in memory (format from the suffix: PNG by default, PDF,
    SVG, ...), then write it atomically."""
    savefig_kwargs.setdefault("format", Path(path).suffix.lstrip(".").lower() or "png")
    check_output(path)  # before the (slow) rendering
    buf = io.BytesIO()
    fig.savefig(buf, **savefig_kwargs)
    return write_bytes(path, buf.getvalue())


def check_figure_format(path: str | os.PathLike[str], what: str = "--plot") -> str:
    """The figure format of ``path``'s suffix (``png`` without one); refuses one matplotlib cannot write."""
    from matplotlib.backend_bases import FigureCanvasBase

    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    known = FigureCanvasBase.get_supported_filetypes()
    if fmt not in known:
        raise OutputError(f"{what} = {os.fspath(path)!r}: unknown figure format {fmt!r}; known: {sorted(known)}")
    return fmt
