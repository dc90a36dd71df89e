"""File helpers: atomic writes, reads that fail with one-line messages, and checks of output paths made
before any work (:func:`check_output_dir`, :func:`check_output_file`)."""

from __future__ import annotations

import errno
import math
import os
import struct
import tempfile
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ..errors import ValidationError


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers never see a half-written file (temporary file in the
    same directory, then rename), with the permissions of a normally created file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def read_text(path, what: str) -> str:
    """The text of ``path``; a missing or unreadable file is a one-line ``ValidationError`` naming it
    and ``what`` it should have been (e.g. "controller file")."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ValidationError(f"{p}: no such {what}") from None
    except IsADirectoryError:
        raise ValidationError(f"{p}: is a directory, not a {what}") from None
    except OSError as exc:
        raise ValidationError(f"{p}: cannot read {what} ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ValidationError(f"{p}: not a text file ({what})") from None


def _nearest_existing(path: Path) -> Path:
    """``path`` or its closest ancestor that exists (the current directory for a relative path)."""
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe(directory: Path, *, make_dir: bool) -> None:
    """Create and remove a temporary file (or, with ``make_dir``, a directory) in ``directory``: the same
    system calls the writers will make, so that an unwritable place is refused before any work."""
    if make_dir:
        os.rmdir(tempfile.mkdtemp(dir=directory, prefix=".frdsynth-probe-"))
    else:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".frdsynth-probe-")
        os.close(fd)
        os.unlink(tmp)


def _check_writable_dir(path: Path, label: str, *, named: bool) -> Path:
    """The checks of :func:`check_output_dir`; ``label`` starts the messages: it names ``path`` itself
    (``named``) or a file to be written in it."""
    if named and path.exists() and not path.is_dir():
        raise ValidationError(f"{label}: is an existing file, not a directory")
    base = _nearest_existing(path)
    if not base.is_dir():
        raise ValidationError(f"{label}: {base} is a file, not a directory")
    try:
        _probe(base, make_dir=base != path)
    except OSError as exc:
        doing = "write in" if base == path else "create a directory in"
        # ENOENT for a directory that exists: a file system that takes no new files (/proc, /sys)
        why = "it takes no new files" if exc.errno == errno.ENOENT else (exc.strerror or str(exc))
        raise ValidationError(f"{label}: cannot {doing} {base} ({why})") from None
    return path


def check_output_dir(path, what: str = "--out") -> Path:
    """Refuse an output directory that could not be written, before any work is done.

    ``path`` must be a directory or not exist yet; the closest existing ancestor must be a directory in
    which a temporary file (when ``path`` exists) or directory (when it is still to be made) can be
    created. The probe is removed at once: nothing is left behind and ``path`` itself is not created
    (a run that fails on bad input leaves no empty directory).

    Parameters
    ----------
    path : str or os.PathLike
    what : str
        The option or argument it came from, e.g. ``"--out"``, ``"--plots"``: the one-line
        ``ValidationError`` starts with ``"<what> <path>: "``.

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    return _check_writable_dir(path, f"{what} {path}", named=True)


def check_output_file(path, what: str) -> Path:
    """Refuse an output file that could not be written, before any work is done: ``path`` must not be a
    directory, and its directory must pass :func:`check_output_dir` (it may still be missing: the
    writers create it). Creates nothing; an existing file is left as it is (the writers replace files
    atomically, which needs a writable directory, not a writable file).

    Parameters
    ----------
    path : str or os.PathLike
    what : str
        The option it came from (``"--json"``, ``"--out"``), or a description of a default path
        (``"output file"``); messages start with ``"<what> <path>: "``.
    """
    path = Path(path)
    label = f"{what} {path}"
    if path.is_dir():
        raise ValidationError(f"{label}: is a directory, not a file")
    if path.name in ("", ".", ".."):
        raise ValidationError(f"{label}: names a directory, not a file")
    _check_writable_dir(path.parent, label, named=False)
    return path


def check_input_file(path, what: str = "file") -> Path:
    """``path`` as a readable regular file, else a one-line ``ValidationError`` naming it and ``what`` it
    should have been: missing, a directory, or unreadable."""
    p = Path(path)
    if not p.exists():
        raise ValidationError(f"{p}: no such file")
    if p.is_dir():
        raise ValidationError(f"{p}: is a directory, not a {what}")
    if not os.access(p, os.R_OK):
        raise ValidationError(f"{p}: cannot read {what} (permission denied)")
    return p


def seconds(value) -> float:
    """``value`` as one positive finite number (a scalar or a one-element real array), else NaN."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        return math.nan
    if arr.dtype.kind not in "iuf" or arr.size != 1:  # no bool, complex, string or object
        return math.nan
    Ts = float(arr.reshape(-1)[0])
    return Ts if math.isfinite(Ts) and Ts > 0 else math.nan


def brief(value) -> str:
    """A value for a one-line message: an array by its shape and type, a scalar as itself."""
    if isinstance(value, (np.ndarray, np.generic)):
        if value.size != 1:
            return f"an array of shape {value.shape}, dtype {value.dtype}"
        value = value.reshape(-1)[0].item()  # -1.0, not np.float64(-1.0)
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def check_sampling_time(value, src: str, what: str = "field 'Ts'") -> float:
    """``value`` as a sampling time in s (one positive finite number, also as a 1-element array), else a
    one-line ``ValidationError``: ``<src>: <what> must be one positive number of seconds (got ...)``."""
    Ts = seconds(value)
    if math.isnan(Ts):
        raise ValidationError(f"{src}: {what} must be one positive number of seconds (got {brief(value)})")
    return Ts


def given_sampling_time(value) -> float:
    """The sampling time the caller gives (``--ts``, ``Ts=``), in seconds; one line when it is not one."""
    Ts = seconds(value)
    if math.isnan(Ts):
        raise ValidationError(f"--ts (Ts) must be one positive number of seconds (got {brief(value)})")
    return Ts


def refuse_repeated_files(paths) -> None:
    """Refuse the same file given twice (by resolved path: also through another relative path or a
    symbolic link): it would count one unit as two plants."""
    seen: dict[Path, str] = {}
    for p in paths:
        key = Path(p).resolve()
        if key in seen:
            again = "" if str(p) == seen[key] else f" (as {seen[key]} and {p})"
            raise ValidationError(f"{p}: the same file is given twice{again}; each plant's data once")
        seen[key] = str(p)


def load_npz(path, *, objects: str, max_bytes: int = 2**30, what: str = "a file here") -> dict[str, np.ndarray]:
    """The arrays of a NumPy ``.npz`` archive, never unpickling (``allow_pickle=False``); a file that is
    not one (corrupt, truncated, of a zip flavour zipfile does not read, an array header declaring more
    than the memory) is a one-line ``ValidationError``, and so is an archive whose members would unpack to
    more than ``max_bytes`` (a zip bomb: zipfile never unpacks more than a member's declared size).
    ``objects`` says what to store instead of the object arrays that would need unpickling (e.g. "store
    names as string arrays"); ``what`` names the kind of file in the size message ("an FRD file")."""
    src = str(path)
    check_input_file(path, "NumPy .npz archive")
    if not zipfile.is_zipfile(path):
        raise ValidationError(f"{src}: not a NumPy .npz archive (numpy.savez writes a zip file; this is not one)")
    try:
        # our own handle: NumPy leaves its file open when the archive is corrupt
        with open(path, "rb") as fh:
            with zipfile.ZipFile(fh) as z:
                total = sum(info.file_size for info in z.infolist())
            if total > max_bytes:
                raise ValidationError(f"{src}: its arrays would unpack to {total} bytes, more than the {max_bytes} "
                                      f"bytes ({max_bytes / 2**30:.3g} GiB) {what} may hold")
            fh.seek(0)
            with np.load(fh, allow_pickle=False) as npz:
                return {k: npz[k] for k in npz.files}
    except ValidationError:
        raise
    except FileNotFoundError:
        raise ValidationError(f"{src}: no such file") from None
    except ValueError as exc:
        if "pickle" in str(exc):
            raise ValidationError(f"{src}: holds object arrays; {objects}") from None
        raise ValidationError(f"{src}: not a readable .npz archive ({first_line(exc)})") from None
    except MemoryError:  # an array header declaring more than the memory (the data is never that long)
        raise ValidationError(f"{src}: not a readable .npz archive (an array declares a shape too large to "
                              "hold)") from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError, NotImplementedError, RuntimeError, zlib.error,
            struct.error, OverflowError) as exc:
        raise ValidationError(f"{src}: not a readable .npz archive ({first_line(exc)})") from None


def first_line(exc: BaseException) -> str:
    """An exception's message on one line (at most 200 characters)."""
    text = " ".join(str(exc).split())
    return text if len(text) <= 200 else text[:197] + "..."
