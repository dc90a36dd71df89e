"""The fleet's result store: one JSON file per finished task under ``DIR/tasks/``, written atomically.

A task is named by a ``key``, a relative path such as ``design/clusters-4/2`` or
``score/per-drive/drive-0007``, and its file is ``DIR/tasks/<key>.json``::

    {"format": "frdsynth.fleet.task/1", "key": KEY, "fingerprint": HEX, "elapsed_s": s, "result": {...}}

The ``fingerprint`` is a hash of everything the task's result depends on (its inputs, the settings, the
fingerprints of the tasks it uses), so a stored result counts as finished only for the same work: a
rerun of the same command skips it (resume), a rerun with other settings in the same directory does it
again. A file that is missing, unreadable, half-written (impossible with atomic writes, but a copy may
be truncated), of another format or fingerprint is not finished. Nothing here talks to Dask: the task
functions write their own results on the workers (:func:`write_result`), the client reads them
(:meth:`TaskStore.finished`).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from ..errors import ValidationError
from ..io.files import atomic_write_bytes, atomic_write_text
from ..io.jsonutil import json_safe

FORMAT = "frdsynth.fleet.task/1"
TASKS_DIR = "tasks"


def fingerprint(inputs) -> str:
    """A stable hash (hex, 20 digits) of JSON-ready ``inputs`` (keys sorted, floats as written by
    ``repr``): equal inputs give equal fingerprints in every process and on every machine."""
    text = json.dumps(json_safe(inputs), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:20]


def file_sha256(path) -> str:
    """The sha256 (hex) of a file's bytes: what a task's inputs name a file by, so that its result is
    stale when the file changes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def copy_file(src, dst) -> str:
    """Copy ``src`` to ``dst`` atomically unless ``dst`` already holds the same bytes; return their sha256."""
    data = Path(src).read_bytes()
    dst = Path(dst)
    if not (dst.exists() and dst.read_bytes() == data):
        atomic_write_bytes(dst, data)
    return hashlib.sha256(data).hexdigest()


def _check_key(key: str) -> str:
    parts = key.split("/")
    if not key or any(p in ("", ".", "..") for p in parts) or key.startswith("/"):
        raise ValidationError(f"not a task key: {key!r}")
    return key


def task_path(root, key: str) -> Path:
    """``root/tasks/<key>.json``."""
    return Path(root) / TASKS_DIR / f"{_check_key(key)}.json"


def write_result(root, key: str, fp: str, result: dict, *, elapsed_s: float) -> None:
    """Store the result of task ``key`` with fingerprint ``fp`` atomically (readers see the old file or
    the complete new one, never a part)."""
    doc = {"format": FORMAT, "key": key, "fingerprint": fp, "elapsed_s": float(elapsed_s), "result": result}
    atomic_write_text(task_path(root, key),
                      json.dumps(json_safe(doc), indent=1, allow_nan=False) + "\n")


def read_result(root, key: str, fp: str) -> dict | None:
    """The stored document of task ``key`` if it is finished with fingerprint ``fp``, else None."""
    try:
        doc = json.loads(task_path(root, key).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if (not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("key") != key
            or doc.get("fingerprint") != fp or not isinstance(doc.get("result"), dict)):
        return None
    return doc


class TaskStore:
    """The store of one fleet directory ``root`` (the client's view)."""

    def __init__(self, root):
        self.root = Path(root)

    def finished(self, key: str, fp: str) -> dict | None:
        """The result of task ``key`` when it is stored with fingerprint ``fp``, else None."""
        doc = read_result(self.root, key, fp)
        return None if doc is None else doc["result"]

    def elapsed_s(self, key: str, fp: str) -> float | None:
        """The stored task's own wall time (s), or None."""
        doc = read_result(self.root, key, fp)
        return None if doc is None else float(doc.get("elapsed_s") or 0.0)
