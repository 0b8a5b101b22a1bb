"""The results store of a sweep: one JSON file per point, written atomically.

Layout of a store directory ``DIR``::

    DIR/sweep.json            the manifest: format, task name, the task's description
    DIR/points/<id>.json      one record per finished point (``id``: :func:`point_id`)

A record is written to a temporary file in ``DIR/points/`` and renamed into place
(:func:`os.replace`), so a reader (or a resumed sweep) never sees half a record, whatever
process is killed when.  Nothing is pickled: records are JSON, with non-finite floats
written as ``null`` (:func:`to_jsonable`).  A file that cannot be read back as a record is
ignored (its point is run again).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["STORE_FORMAT", "ResultStore", "point_id", "to_jsonable"]

#: Version of the store layout (manifest and records).
STORE_FORMAT = 1
MANIFEST = "sweep.json"
POINTS = "points"


def to_jsonable(value: Any, where: str = "results") -> Any:
    """``value`` as plain JSON data: numpy scalars and arrays converted, NaN/inf -> None.

    Raises
    ------
    TypeError
        For anything else that JSON cannot hold (the message names where it was found).
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (np.bool_,)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist(), where)
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{where}: key {k!r} is not a str (JSON objects have str keys)")
            out[k] = to_jsonable(v, f"{where}.{k}")
        return out
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v, f"{where}[{i}]") for i, v in enumerate(value)]
    raise TypeError(f"{where}: {value!r} of type {type(value).__name__} is not JSON data "
                    "(accepted: None, bool, int, float, str, lists and str-keyed dicts of "
                    "them, numpy scalars and arrays)")


def point_id(params: Mapping[str, Any], seed: int | None) -> str:
    """The point's identity in a store: a BLAKE2b digest of its parameters and seed.

    The parameters are hashed as canonical JSON (keys sorted, floats by ``repr``), so a
    point given again, in any order of its keys, has the same id.
    """
    text = json.dumps({"params": dict(params), "seed": seed}, sort_keys=True,
                      separators=(",", ":"))
    return hashlib.blake2b(text.encode(), digest_size=10).hexdigest()


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


class ResultStore:
    """A sweep's records on disk (module docstring).

    Parameters
    ----------
    path : str or Path
        The store directory (created with its ``points/`` folder).

    Raises
    ------
    ValueError
        If ``path`` exists and is not a directory, or cannot be written.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        if not isinstance(path, (str, os.PathLike)) or not str(path).strip():
            raise TypeError(f"ResultStore: parameter 'store' = {path!r} is not a folder name "
                            "(accepted: a str or path of a writable folder)")
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            raise ValueError(f"ResultStore: parameter 'store' = {str(path)!r} exists and is "
                             "not a folder")
        try:
            self.points_dir.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=self.points_dir):
                pass
        except OSError as err:
            raise ValueError(f"ResultStore: parameter 'store' = {str(path)!r} cannot be "
                             f"written ({err.strerror or err})") from None

    @property
    def points_dir(self) -> Path:
        return self.path / POINTS

    def __repr__(self) -> str:
        return f"ResultStore({str(self.path)!r})"

    # ------------------------------------------------------------------ manifest
    def manifest(self) -> dict[str, Any] | None:
        """The manifest, or None for a new store."""
        p = self.path / MANIFEST
        if not p.exists():
            return None
        try:
            return json.loads(p.read_text())
        except (OSError, ValueError) as err:
            raise ValueError(f"ResultStore: {str(p)!r} is not a sweep manifest ({err})") \
                from None

    def claim(self, task_name: str, description: Mapping[str, Any]) -> None:
        """Write the manifest of a new store, or check that an existing one is this sweep's.

        Raises
        ------
        ValueError
            If the store holds a sweep of another task or of another description (its
            records would not be results of this one): the message shows both.
        """
        desc = to_jsonable(dict(description), "task description")
        old = self.manifest()
        if old is None:
            _atomic_write(self.path / MANIFEST, json.dumps(
                {"format": STORE_FORMAT, "task": task_name, "description": desc},
                indent=2, sort_keys=True) + "\n")
            return
        if old.get("format") != STORE_FORMAT:
            raise ValueError(f"ResultStore: {str(self.path)!r} has store format "
                             f"{old.get('format')!r}; this version reads {STORE_FORMAT}")
        if old.get("task") != task_name or old.get("description") != desc:
            raise ValueError(
                f"ResultStore: {str(self.path)!r} holds the sweep of task "
                f"{old.get('task')!r} {json.dumps(old.get('description'), sort_keys=True)}, "
                f"not of task {task_name!r} {json.dumps(desc, sort_keys=True)}; give another "
                "store to run it (or delete that one)")

    # ------------------------------------------------------------------ records
    def write(self, record: Mapping[str, Any]) -> Path:
        """Write one record atomically as ``points/<id>.json``."""
        text = json.dumps(to_jsonable(dict(record), "record"), indent=1, sort_keys=True,
                          allow_nan=False)
        path = self.points_dir / f"{record['id']}.json"
        _atomic_write(path, text + "\n")
        return path

    def read(self, pid: str) -> dict[str, Any] | None:
        """The record of point ``pid``, or None (absent or unreadable)."""
        try:
            rec = json.loads((self.points_dir / f"{pid}.json").read_text())
        except (OSError, ValueError):
            return None
        if not isinstance(rec, dict) or rec.get("id") != pid or "status" not in rec:
            return None
        return rec

    def records(self) -> Iterator[dict[str, Any]]:
        """Every readable record in the store (in file-name order)."""
        for p in sorted(self.points_dir.glob("*.json")):
            rec = self.read(p.stem)
            if rec is not None:
                yield rec
