"""What runs on a worker: the per-process model cache and the evaluation of one point.

:func:`execute_point` is the function the runner sends to a worker (or calls in-process for
a serial sweep) for every point; it never raises for a failing task: the error becomes the
point's record.  :func:`worker_model` keeps the models a task builds, one per key per
process, so that a worker compiles (or loads from the on-disk cache of
:mod:`etadesign.fast.cache`) a closed loop once and runs all its points on it.
"""

from __future__ import annotations

import os
import socket
import threading
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable, Mapping
from datetime import datetime, timezone
from typing import Any

from etadesign.sweep.store import to_jsonable

__all__ = ["MODEL_CACHE_SIZE", "worker_model", "clear_worker_models", "execute_point",
           "error_record", "base_record"]

#: How many models one process keeps (least recently used dropped first).
MODEL_CACHE_SIZE = 8

_MODELS: OrderedDict[tuple[str, int], Any] = OrderedDict()
_LOCK = threading.RLock()


def worker_model(key: str, build: Callable[[], Any]) -> Any:
    """The model of ``key`` in this process, built by ``build()`` on first use.

    One model per key and thread: a run changes its model's parameters for its duration,
    so two threads of one worker (an existing cluster started with several threads per
    worker) never share one.  The runner's own clusters have one thread per process.

    Parameters
    ----------
    key : str
        The model's identity (a task's ``cache_key``): two tasks that give the same key
        share the model in a worker.
    build : callable
        Makes the model (e.g. builds a closed loop and compiles it, or loads it from the
        on-disk cache); called once per process and key.
    """
    if not isinstance(key, str) or not key:
        raise TypeError(f"worker_model: parameter 'key' = {key!r} is not a non-empty str")
    slot = (key, threading.get_ident())      # a model is not shared between threads
    with _LOCK:
        if slot in _MODELS:
            _MODELS.move_to_end(slot)
            return _MODELS[slot]
        model = build()
        _MODELS[slot] = model
        while len(_MODELS) > MODEL_CACHE_SIZE:
            _MODELS.popitem(last=False)
        return model


def clear_worker_models() -> None:
    """Forget the models of this process."""
    with _LOCK:
        _MODELS.clear()


def base_record(point: Mapping[str, Any]) -> dict[str, Any]:
    """The fields of a record that identify its point: ``id``, ``index``, ``params``,
    ``seed``."""
    return {"id": point["id"], "index": point["index"], "params": dict(point["params"]),
            "seed": point["seed"]}


def error_record(point: Mapping[str, Any], err: BaseException, *,
                 wall_s: float | None = None, cpu_s: float | None = None,
                 started: str | None = None, worker: str | None = None) -> dict[str, Any]:
    """The record of a point whose task raised ``err`` (or whose worker was lost)."""
    frames = traceback.extract_tb(err.__traceback__)
    where = f"{frames[-1].filename}:{frames[-1].lineno} in {frames[-1].name}" if frames else ""
    return {**base_record(point), "status": "error",
            "error": {"type": type(err).__name__, "message": " ".join(str(err).split()),
                      "where": where},
            "results": None,
            "run": {"wall_s": wall_s, "cpu_s": cpu_s, "started_utc": started,
                    "worker": worker}}


def execute_point(task: Callable[[dict], Mapping[str, Any]],
                  point: Mapping[str, Any]) -> dict[str, Any]:
    """Evaluate ``task`` at ``point`` and return the point's record (never raises).

    ``task`` receives ``{"params": {...}, "seed": seed}`` (a fresh dict); its result must
    be JSON data (:func:`~etadesign.sweep.store.to_jsonable`).  The record: ``id``,
    ``index``, ``params``, ``seed``, ``status`` (``"ok"`` or ``"error"``), ``error`` (None or
    ``{type, message, where}``), ``results`` and ``run`` (``wall_s``, ``cpu_s``: the
    process's CPU time, ``started_utc``, ``worker``: the host and process), the only fields
    that differ between two runs of the same point.
    """
    worker = f"{socket.gethostname()}:{os.getpid()}"
    started = datetime.now(timezone.utc).isoformat(timespec="milliseconds")
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        out = task({"params": dict(point["params"]), "seed": point["seed"]})
        if not isinstance(out, Mapping):
            raise TypeError(f"the task returned {type(out).__name__}, not a dict of results")
        results = to_jsonable(dict(out))
    except Exception as err:                      # the point fails, the sweep goes on
        return error_record(point, err, wall_s=time.perf_counter() - t0,
                            cpu_s=time.process_time() - c0, started=started, worker=worker)
    return {**base_record(point), "status": "ok", "error": None, "results": results,
            "run": {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
                    "started_utc": started, "worker": worker}}
