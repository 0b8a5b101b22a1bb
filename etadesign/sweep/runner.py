"""The sweep runner: points of one task, serial or on dask.distributed, into a store.

See the package docstring (:mod:`etadesign.sweep`) for the task contract.
"""

from __future__ import annotations

import itertools
import json
import logging
import math
import numbers
import os
import re
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from etadesign.sweep.store import ResultStore, point_id
from etadesign.sweep.worker import error_record, execute_point

__all__ = ["SweepResult", "run_sweep", "grid_points", "normalise_points", "task_name",
           "default_workers", "local_cluster", "LOCAL_CLUSTER_CONFIG", "DEFAULT_RETRIES",
           "MAX_POINTS"]

#: How often a point may be retried (its task raised inside dask, or its worker died).
DEFAULT_RETRIES = 3
#: The most points one sweep takes.
MAX_POINTS = 1_000_000

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------- points
def _check_value(owner: str, name: str, v: Any) -> Any:
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, numbers.Real):         # 1 and 1.0 are one value (one point id)
        if not math.isfinite(float(v)):
            raise ValueError(f"{owner}: parameter {name!r} = {v!r} is outside the accepted "
                             "range (-inf, inf) (a finite number)")
        return float(v)
    if isinstance(v, str):
        return v
    raise TypeError(f"{owner}: parameter {name!r} = {v!r} has type {type(v).__name__}; "
                    "accepted: a finite real number, a bool or a str")


def _check_seed(owner: str, seed: Any) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"{owner}: seed = {seed!r} has type {type(seed).__name__}; accepted: "
                        "None or an int in [0, 2**63)")
    if not 0 <= int(seed) < 2**63:
        raise ValueError(f"{owner}: seed = {seed!r} is outside the accepted range [0, 2**63)")
    return int(seed)


def grid_points(grid: Mapping[str, Sequence[Any]],
                seeds: Sequence[int | None] | None = None) -> list[dict[str, Any]]:
    """The points of a Cartesian grid: every combination of the values, for every seed.

    Parameters
    ----------
    grid : mapping of str to sequence
        Parameter name (e.g. ``"eta.K_eta"``) -> its values; the first name varies
        slowest.  An empty grid gives one point without parameters per seed.
    seeds : sequence of int or None, optional
        The seeds of each parameter set (innermost); default ``[None]``.

    Returns
    -------
    list of dict
        ``{"params": {...}, "seed": seed}`` in grid order.
    """
    if not isinstance(grid, Mapping):
        raise TypeError(f"grid_points: parameter 'grid' = {grid!r} is not a mapping of "
                        "parameter names to sequences of values")
    names = list(grid)
    values = []
    for name in names:
        vals = grid[name]
        if isinstance(vals, (str, bytes)) or not isinstance(vals, Iterable):
            raise TypeError(f"grid_points: grid[{name!r}] = {vals!r} is not a sequence of "
                            "values")
        vals = list(vals)
        if not vals:
            raise ValueError(f"grid_points: grid[{name!r}] is empty; accepted: at least one "
                             "value")
        values.append(vals)
    seeds = [None] if seeds is None else list(seeds)
    if not seeds:
        raise ValueError("grid_points: parameter 'seeds' is empty; accepted: at least one "
                         "seed (or None)")
    n = math.prod(len(v) for v in values) * len(seeds)
    if n > MAX_POINTS:
        raise ValueError(f"grid_points: the grid has {n} points; accepted: at most "
                         f"{MAX_POINTS}")
    return [{"params": dict(zip(names, combo, strict=True)), "seed": s}
            for combo in itertools.product(*values) for s in seeds]


def normalise_points(points: Iterable[Mapping[str, Any]], owner: str = "run_sweep"
                     ) -> list[dict[str, Any]]:
    """Checked points with their ``index`` and ``id`` (:func:`~etadesign.sweep.store.point_id`).

    Each point is a mapping with ``params`` (a mapping of names to finite numbers, bools or
    strings; numbers become floats, so ``1`` and ``1.0`` are one point) and optionally
    ``seed`` (None or an int >= 0).

    Raises
    ------
    TypeError, ValueError
        For a malformed point, a bad value, or a point given twice.
    """
    if isinstance(points, Mapping) or not isinstance(points, Iterable):
        raise TypeError(f"{owner}: parameter 'points' = {points!r} is not a sequence of "
                        "points ({'params': {...}, 'seed': ...})")
    out, seen = [], {}
    for i, p in enumerate(points):
        if not isinstance(p, Mapping):
            raise TypeError(f"{owner}: point {i} = {p!r} is not a mapping with 'params' and "
                            "'seed'")
        extra = sorted(set(p) - {"params", "seed"})
        if extra:
            raise ValueError(f"{owner}: point {i} has key(s) {extra}; accepted: 'params', "
                             "'seed'")
        params = p.get("params", {})
        if not isinstance(params, Mapping):
            raise TypeError(f"{owner}: point {i}: 'params' = {params!r} is not a mapping of "
                            "parameter names to values")
        checked = {}
        for k, v in params.items():
            if not isinstance(k, str) or not k:
                raise TypeError(f"{owner}: point {i}: parameter name {k!r} is not a "
                                "non-empty str")
            checked[k] = _check_value(f"{owner}: point {i}", k, v)
        seed = _check_seed(f"{owner}: point {i}", p.get("seed"))
        pid = point_id(checked, seed)
        if pid in seen:
            raise ValueError(f"{owner}: point {i} {json.dumps(checked)} seed {seed} repeats "
                             f"point {seen[pid]}")
        seen[pid] = i
        out.append({"index": i, "id": pid, "params": checked, "seed": seed})
    if not out:
        raise ValueError(f"{owner}: parameter 'points' is empty; accepted: at least one point")
    if len(out) > MAX_POINTS:
        raise ValueError(f"{owner}: {len(out)} points; accepted: at most {MAX_POINTS}")
    return out


def task_name(task: Any) -> str:
    """The task's ``name`` attribute, or its type's (its function's) name."""
    name = getattr(task, "name", None)
    if isinstance(name, str) and name:
        return name
    return getattr(task, "__name__", type(task).__name__)


def _describe(task: Any) -> dict[str, Any]:
    d = getattr(task, "describe", None)
    desc = d() if callable(d) else {}
    if not isinstance(desc, Mapping):
        raise TypeError(f"run_sweep: task.describe() returned {type(desc).__name__}, not a "
                        "dict")
    key = getattr(task, "cache_key", None)
    return {"cache_key": key, **dict(desc)}


# --------------------------------------------------------------------------- result
@dataclass
class SweepResult:
    """The records of a sweep, in the order of its points.

    Attributes
    ----------
    task : str
        The task's name.
    store : Path
        The results store (:class:`~etadesign.sweep.store.ResultStore`).
    records : list of dict
        One record per point (:func:`~etadesign.sweep.worker.execute_point`), in point
        order; the fields of each are ``id``, ``index``, ``params``, ``seed``, ``status``
        (``"ok"`` or ``"error"``), ``error``, ``results`` and ``run``.
    n_run : int
        Points evaluated by this call.
    n_resumed : int
        Points whose record was already in the store (skipped).
    wall_time : float
        Wall time of the call (s), the cluster's start included.
    scheduler : str
        ``"serial"``, ``"local"`` (a LocalCluster of this call) or the address used.
    workers : int
        Worker processes (1 for serial).
    """

    task: str
    store: Path
    records: list[dict[str, Any]]
    n_run: int = 0
    n_resumed: int = 0
    wall_time: float = 0.0
    scheduler: str = "serial"
    workers: int = 1

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return iter(self.records)

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self.records[i]

    def __repr__(self) -> str:
        return (f"SweepResult(task={self.task!r}, points={len(self)}, ok={self.n_ok}, "
                f"errors={self.n_error}, resumed={self.n_resumed}, "
                f"scheduler={self.scheduler!r}, workers={self.workers}, "
                f"wall_time={self.wall_time:.2f} s, store={str(self.store)!r})")

    @property
    def n_ok(self) -> int:
        """Points whose task returned results."""
        return sum(r["status"] == "ok" for r in self.records)

    @property
    def n_error(self) -> int:
        """Points whose task raised (or whose worker was lost more often than allowed)."""
        return sum(r["status"] == "error" for r in self.records)

    @property
    def errors(self) -> list[dict[str, Any]]:
        """The records of the failed points."""
        return [r for r in self.records if r["status"] == "error"]

    def values(self, name: str) -> np.ndarray:
        """A result (or a parameter) of every point as a float array, NaN where missing."""
        out = np.full(len(self.records), np.nan)
        for i, r in enumerate(self.records):
            v = (r.get("results") or {}).get(name, r["params"].get(name))
            if isinstance(v, (bool, numbers.Real)):
                out[i] = float(v)
        return out

    def rows(self) -> list[dict[str, Any]]:
        """One flat dict per point: ``index``, ``id``, ``seed``, ``status`` (the point's:
        ``"ok"`` or ``"error"``), ``error`` (the message), ``error_type``, ``wall_s``,
        ``cpu_s``, ``worker``, the parameters by name, and the results (a nested dict's keys
        joined with ``.``).  A parameter or result whose name is taken by an earlier column
        is prefixed ``params.`` or ``results.`` (e.g. a run's own ``status`` becomes
        ``results.status``)."""
        out = []
        for r in self.records:
            err = r.get("error") or {}
            run = r.get("run") or {}
            row = {"index": r["index"], "id": r["id"], "seed": r["seed"],
                   "status": r["status"], "error": err.get("message"),
                   "error_type": err.get("type"), "wall_s": run.get("wall_s"),
                   "cpu_s": run.get("cpu_s"), "worker": run.get("worker")}
            for prefix, part in (("params.", r["params"]),
                                 ("results.", _flatten(r.get("results") or {}))):
                for k, v in part.items():
                    row[f"{prefix}{k}" if k in row else k] = v
            out.append(row)
        return out

    def to_pandas(self):
        """The :meth:`rows` as a ``pandas.DataFrame`` (pandas installed separately:
        ``pip install -e '.[pandas]'``)."""
        import pandas as pd

        return pd.DataFrame(self.rows())

    def write_csv(self, path: str | os.PathLike) -> Path:
        """Write the :meth:`rows` as CSV (every column any row has; empty where missing)."""
        import csv

        rows = self.rows()
        cols: dict[str, None] = {}
        for r in rows:
            cols.update(dict.fromkeys(r))
        path = Path(path)
        with path.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(cols))
            w.writeheader()
            for r in rows:
                w.writerow({k: (json.dumps(v) if isinstance(v, (list, dict)) else v)
                            for k, v in r.items()})
        return path

    @classmethod
    def from_store(cls, store: str | os.PathLike | ResultStore) -> SweepResult:
        """The records of a store, in the order of their points' indices."""
        st = store if isinstance(store, ResultStore) else ResultStore(store)
        man = st.manifest() or {}
        recs = sorted(st.records(), key=lambda r: r["index"])
        return cls(task=man.get("task", ""), store=st.path, records=recs, n_resumed=len(recs))


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


# --------------------------------------------------------------------------- runner
_ADDRESS = re.compile(r"^(tcp|tls|inproc|ucx|ws|wss)://\S+$|^[\w.\-\[\]:]+:\d+$")


def _check_scheduler(scheduler: Any, workers: Any) -> tuple[str | None, int | None]:
    if scheduler is not None:
        if not isinstance(scheduler, str) or not (scheduler == "serial"
                                                  or _ADDRESS.match(scheduler)):
            raise ValueError(f"run_sweep: parameter 'scheduler' = {scheduler!r}; accepted: "
                             "None (a local cluster), 'serial' (in this process) or a "
                             "scheduler address such as 'tcp://host:8786'")
    if workers is not None:
        if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) \
                or workers < 1:
            raise ValueError(f"run_sweep: parameter 'workers' = {workers!r} is outside the "
                             "accepted range: an int >= 1 (or None: one per core)")
        if scheduler is not None and scheduler != "serial":
            raise ValueError(f"run_sweep: parameter 'workers' = {workers!r} applies to a "
                             "local cluster only; an existing cluster at "
                             f"{scheduler!r} has its own workers")
        workers = int(workers)
    return scheduler, workers


def default_workers() -> int:
    """Worker processes of a local cluster: one per core this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                                     # pragma: no cover - platform
        return max(1, os.cpu_count() or 1)


class _Progress:
    """A tqdm bar named per task with ok/error counts (or nothing)."""

    def __init__(self, enabled: bool, name: str, total: int, done: int) -> None:
        self.bar = None
        self.ok = self.err = 0
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, initial=done, desc=name, unit="point",
                            dynamic_ncols=True)

    def update(self, rec: Mapping[str, Any]) -> None:
        if rec["status"] == "ok":
            self.ok += 1
        else:
            self.err += 1
        if self.bar is not None:
            self.bar.set_postfix(ok=self.ok, error=self.err, refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_sweep(task: Callable[[dict], Mapping[str, Any]],
              points: Iterable[Mapping[str, Any]], *, store: str | os.PathLike | ResultStore,
              scheduler: str | None = None, workers: int | None = None,
              progress: bool = True, retries: int = DEFAULT_RETRIES,
              rerun_errors: bool = False) -> SweepResult:
    """Evaluate ``task`` at every point, writing each point's record as it completes.

    Parameters
    ----------
    task : callable
        ``task(point) -> dict`` (the contract of :mod:`etadesign.sweep`): picklable, with a
        ``name`` (the progress bar's label) and a ``cache_key`` (its model in a worker's
        cache); optionally ``describe()``, ``check(points)`` and ``prepare()``.
    points : iterable of dict
        ``{"params": {name: value}, "seed": int | None}`` (:func:`grid_points` makes a
        grid); no point twice.
    store : str, Path or ResultStore
        The results store (created if new).  A store that already holds records of this
        task (same ``name`` and ``describe()``) is resumed: its finished points are
        skipped; a store of another task is refused.
    scheduler : None, "serial" or str
        None: a ``LocalCluster`` of ``workers`` processes (one thread each) started for
        this call and closed after it; ``"serial"``: every point in this process, in
        order; an address (``"tcp://host:8786"``): an existing cluster.
    workers : int, optional
        Worker processes of the local cluster (default: one per core).
    progress : bool
        Show a progress bar (counts, rate, ETA) named after the task.
    retries : int
        Distributed: how often a point is retried when its worker dies while running it
        (dask's ``allowed-failures`` of the local cluster) or dask raises for it; a point
        still unfinished after that is recorded as an error (``KilledWorker``).
    rerun_errors : bool
        Run again the points whose stored record is an error (default: they count as
        finished).

    Returns
    -------
    SweepResult
        Every point's record, in point order, and the call's counts and wall time.

    Raises
    ------
    TypeError, ValueError
        For a bad argument, point, or a store of another task, before any point runs;
        whatever ``task.check(points)`` raises.
    OSError
        If the cluster at ``scheduler`` cannot be reached.

    Notes
    -----
    A failing point (its task raises) is recorded with ``status = "error"`` and the error's
    type, message and place; the sweep goes on.  Records are written by this process as
    results arrive, so a worker that dies loses no finished point; the points it was
    running are run again on another worker.  Records differ between runs only in their
    ``run`` field (wall time, start time, worker): a serial and a distributed sweep of
    the same task give the same ``results``.
    """
    t0 = time.perf_counter()
    if not callable(task):
        raise TypeError(f"run_sweep: parameter 'task' = {task!r} is not callable "
                        "(task(point) -> dict)")
    key = getattr(task, "cache_key", None)
    if not isinstance(key, str) or not key:
        raise TypeError(f"run_sweep: task {task!r} has no 'cache_key' (a non-empty str naming "
                        "its model in a worker's cache)")
    scheduler, workers = _check_scheduler(scheduler, workers)
    if isinstance(retries, bool) or not isinstance(retries, numbers.Integral) or retries < 0:
        raise ValueError(f"run_sweep: parameter 'retries' = {retries!r} is outside the "
                         "accepted range: an int >= 0")
    pts = normalise_points(points)
    name = task_name(task)
    check = getattr(task, "check", None)
    if callable(check):
        check([{"params": dict(p["params"]), "seed": p["seed"]} for p in pts])
    st = store if isinstance(store, ResultStore) else ResultStore(store)
    st.claim(name, _describe(task))

    done: dict[str, dict[str, Any]] = {}
    for p in pts:
        rec = st.read(p["id"])
        if rec is not None and (rec["status"] == "ok" or not rerun_errors):
            done[p["id"]] = rec
    pending = [p for p in pts if p["id"] not in done]
    n_workers = 1 if scheduler == "serial" else (workers or default_workers())
    where = "serial" if scheduler == "serial" else ("local" if scheduler is None else scheduler)
    bar = _Progress(progress, name, len(pts), len(done))
    try:
        if pending:
            if scheduler == "serial":
                for p in pending:
                    rec = execute_point(task, p)
                    st.write(rec)
                    done[p["id"]] = rec
                    bar.update(rec)
            else:
                n_workers = _run_distributed(task, pending, st, done, bar, scheduler,
                                             n_workers, retries)
    finally:
        bar.close()
    records = [done[p["id"]] for p in pts if p["id"] in done]
    return SweepResult(task=name, store=st.path, records=records, n_run=len(pending),
                       n_resumed=len(pts) - len(pending), wall_time=time.perf_counter() - t0,
                       scheduler=where, workers=n_workers)


#: dask settings of the runner's local clusters (passed on to their worker processes): no
#: statistical profiler (it samples each worker's stack every 10 ms), and the system and
#: memory monitors and the event-loop tick at 0.5-2 s instead of 20-500 ms: the CPU time
#: they take is the points'.  Nor dask's ``MALLOC_TRIM_THRESHOLD_=65536`` for the workers:
#: with it glibc returns freed memory to the system at every small numpy temporary, and a
#: simulation took 11 % more CPU time than in a process without it (measured on the 9-bus
#: load step).
LOCAL_CLUSTER_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                        "distributed.worker.profile.enabled": False,
                        "distributed.admin.system-monitor.interval": "2s",
                        "distributed.worker.memory.monitor-interval": "1s",
                        "distributed.admin.tick.interval": "500ms"}


def local_cluster(n_workers: int | None = None, *, retries: int = DEFAULT_RETRIES) -> Any:
    """A ``distributed.LocalCluster`` as :func:`run_sweep` starts one: ``n_workers``
    processes (default one per core) of one thread, no dashboard, quiet logs,
    :data:`LOCAL_CLUSTER_CONFIG`, a point retried ``retries`` times when its worker dies."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({**LOCAL_CLUSTER_CONFIG,
                          "distributed.scheduler.allowed-failures": retries}):
        return LocalCluster(n_workers=n_workers or default_workers(), threads_per_worker=1,
                            processes=True, dashboard_address=":0",
                            silence_logs=logging.CRITICAL)


def _run_distributed(task: Any, pending: list[dict[str, Any]], st: ResultStore,
                     done: dict[str, dict[str, Any]], bar: _Progress, scheduler: str | None,
                     n_workers: int, retries: int) -> int:
    from distributed import Client, as_completed

    prepare = getattr(task, "prepare", None)
    cluster = None
    if scheduler is None:
        if callable(prepare):            # e.g. fill the on-disk model cache, once
            prepare()
        cluster = local_cluster(n_workers, retries=retries)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as err:
            raise OSError(f"run_sweep: cannot reach the dask scheduler at "
                          f"{scheduler!r} ({err})") from None
        n_workers = max(1, len(client.scheduler_info().get("workers", {})))
    try:
        slug = re.sub(r"[^\w.-]+", "_", task_name(task))
        futures = {client.submit(execute_point, task, p, key=f"{slug}-{p['id']}",
                                 retries=retries, pure=False): p for p in pending}
        for fut in as_completed(futures):
            p = futures[fut]
            try:
                rec = fut.result()
            except Exception as err:             # the worker was lost too often, or dask
                rec = error_record(p, err)
            st.write(rec)
            done[p["id"]] = rec
            bar.update(rec)
            fut.release()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return n_workers
