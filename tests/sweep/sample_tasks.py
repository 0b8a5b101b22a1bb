"""Small picklable tasks of the sweep tests (importable by the workers: ``tests.sweep``)."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class DrawTask:
    """``y = 2 a``, a seeded normal draw, and a failure at ``a == fail_at``; each call is
    logged as a file in ``log_dir`` (when given) so that the tests can count evaluations."""

    log_dir: str = ""
    fail_at: float | None = None
    delay: float = 0.0
    name: str = "draw"
    cache_key: str = "draw-model"

    def describe(self) -> dict:
        return {"fail_at": self.fail_at}

    def __call__(self, point: dict) -> dict:
        a = point["params"]["a"]
        if self.log_dir:
            Path(self.log_dir, f"{a:g}-{point['seed']}-{os.getpid()}-{time.time_ns()}"
                 ).touch()
        if self.delay:
            time.sleep(self.delay)
        if self.fail_at is not None and a == self.fail_at:
            raise ValueError(f"a = {a:g} is the failing point")
        rng = np.random.default_rng(point["seed"])
        return {"y": 2.0 * a, "draw": rng.standard_normal(), "vec": np.arange(3) * a,
                "nan": float("nan")}


@dataclass(frozen=True)
class DieOnceTask:
    """Kills its worker process (``os._exit``) the first time it meets ``a == die_at``,
    leaving a marker file with the dying process's id; later attempts succeed."""

    marker: str
    die_at: float
    delay: float = 0.2
    name: str = "die-once"
    cache_key: str = "die-once-model"

    def __call__(self, point: dict) -> dict:
        a = point["params"]["a"]
        time.sleep(self.delay)
        if a == self.die_at and not Path(self.marker).exists():
            Path(self.marker).write_text(str(os.getpid()))
            os._exit(17)
        return {"y": 2.0 * a, "pid": os.getpid()}


def draw_factory(spec) -> DrawTask:
    """A study factory (``study = "tests.sweep.sample_tasks:draw_factory"``): option
    ``fail_at``."""
    from etadesign.sweep.spec import option_number, reject_unknown_options

    reject_unknown_options(spec, ("fail_at",))
    fail = option_number(spec, "fail_at", 0.0) if "fail_at" in spec.options else None
    return DrawTask(fail_at=fail)


_BUILDS = []


@dataclass(frozen=True)
class ModelTask:
    """Returns the token of the model :func:`~etadesign.sweep.worker_model` gave it: a
    token is ``<pid>:<builds so far in this process>``."""

    name: str = "model"
    cache_key: str = "model-task"

    def build(self) -> str:
        _BUILDS.append(1)
        return f"{os.getpid()}:{len(_BUILDS)}"

    def __call__(self, point: dict) -> dict:
        from etadesign.sweep import worker_model

        time.sleep(0.05)
        return {"token": worker_model(self.cache_key, self.build)}
