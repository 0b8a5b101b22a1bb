"""Sweeps: many runs of one compiled model at different run-time parameters and seeds.

One runner for every study that runs many simulations or analyses: the points of a sweep
are ``params=`` sets (and a seed) of one model; they run serially in this process or on
dask.distributed (a local cluster of one single-threaded process per core, or an existing
cluster), each point's record written to a results store on disk as it completes.

>>> from etadesign.sweep import LoadStepMuTask, grid_points, run_sweep
>>> task = LoadStepMuTask(case="wscc9", control="eta", t_final=30.0)
>>> pts = grid_points({"eta.K_eta": [0.25, 0.5, 1.0], "limiter.i_max": [1.9, 2.4]})
>>> res = run_sweep(task, pts, store="out/kmu")              # doctest: +SKIP
>>> res.to_pandas()[["eta.K_eta", "limiter.i_max", "status", "mu"]]   # doctest: +SKIP

The task contract (stable)
--------------------------
A task is a **picklable callable** ``task(point) -> dict`` with:

=================  ==========================================================================
``task(point)``    ``point = {"params": {name: value, ...}, "seed": int | None}``; returns a
                   dict of JSON data (None, bool, int, float, str, lists and str-keyed dicts;
                   numpy scalars and arrays are converted; NaN and inf are stored as null).
                   Raising marks the point ``"error"`` (type, message, place recorded); the
                   sweep goes on.  It must depend on the point only (and the task's own
                   fields), not on the process: a seed drives every random draw.
``cache_key``      str: the identity of the model the task runs on.  In a worker,
                   ``worker_model(task.cache_key, build)`` returns the model built once per
                   process (a compiled closed loop, loaded from the disk cache of
                   :mod:`etadesign.fast.cache` when it is there), so each worker compiles or
                   loads once and every later point is a parameter change.  Tasks giving the
                   same key share the model.
``name``           str, optional: the progress bar's and the store's label (default: the
                   type's name).
``describe()``     optional: a JSON-able dict of everything the results depend on besides
                   the point (case, horizon, options).  It is kept in the store's manifest; a
                   store is resumed only by the same ``name`` and description.
``check(points)``  optional: called once before anything runs, in the calling process, with
                   every point; raises ValueError/TypeError naming the bad parameter, its
                   value and its accepted range.
``prepare()``      optional: called once in the calling process before a local cluster
                   starts (e.g. compile the model so that the workers load it from disk).
=================  ==========================================================================

A point's record (one JSON file in ``STORE/points/<id>.json``): ``id`` (digest of params
and seed), ``index``, ``params``, ``seed``, ``status`` (``"ok"``/``"error"``), ``error``
(None or ``{type, message, where}``), ``results`` (the task's dict) and ``run``
(``wall_s``, ``cpu_s``, ``started_utc``, ``worker``): only ``run`` differs between two
evaluations of a point, serial or distributed.

Guarantees: a re-run with the same store skips the finished points (``rerun_errors=True``
retries the failed ones); records are written by the calling process as they arrive, so a
worker that dies loses no finished point, and the points it was running are retried on
another worker (up to ``retries`` times, dask's ``allowed-failures``; then recorded as a
``KilledWorker`` error).

A study for the ``etadesign sweep SPEC.toml`` command is a factory ``factory(spec) ->
task`` (:mod:`etadesign.sweep.spec`): ``load_step_mu`` is built in
(:class:`~etadesign.sweep.tasks.LoadStepMuTask`); ``noise`` resolves to
``etadesign.studies.noise:sweep_task``; any other is named ``"package.module:factory"``.
"""

from etadesign.sweep.runner import (
    DEFAULT_RETRIES,
    SweepResult,
    default_workers,
    grid_points,
    local_cluster,
    normalise_points,
    run_sweep,
)
from etadesign.sweep.spec import STUDIES, SweepSpec, load_spec, parse_spec, resolve_study
from etadesign.sweep.store import ResultStore, point_id, to_jsonable
from etadesign.sweep.tasks import LoadStepMuTask, load_step_mu_task
from etadesign.sweep.worker import clear_worker_models, execute_point, worker_model

__all__ = ["run_sweep", "SweepResult", "grid_points", "normalise_points", "default_workers",
           "local_cluster",
           "DEFAULT_RETRIES", "ResultStore", "point_id", "to_jsonable", "worker_model",
           "clear_worker_models", "execute_point", "SweepSpec", "load_spec", "parse_spec",
           "resolve_study", "STUDIES", "LoadStepMuTask", "load_step_mu_task"]
