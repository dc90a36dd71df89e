"""File helpers: atomic writes and reads that fail with one-line messages."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path as FsPath

from ..errors import ValidationError


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers never see a half-written file (temporary file in the
    same directory, then rename), with the permissions of a normally created file."""
    path = FsPath(path)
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
    p = FsPath(path)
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
