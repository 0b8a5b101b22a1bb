"""Suite-wide fixtures.

The compiled-model cache (:mod:`etadesign.fast.cache`) and numba's cache of the kernels go
to a temporary directory for the whole session, so the suite never writes into the user's
cache (``~/.cache/etadesign``) and never reads an entry a previous run left there.
Subprocesses started by tests inherit the setting.
"""

from __future__ import annotations

import os

# One BLAS/OpenMP thread per test process: the suite runs one process per core, and
# OpenBLAS threads spinning on shared cores made single eigenvalue problems 50x slower.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def isolated_cache_dir(tmp_path_factory):
    """``ETADESIGN_CACHE_DIR`` set to a fresh temporary directory for the session."""
    path = tmp_path_factory.mktemp("etadesign-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ETADESIGN_CACHE_DIR", str(path))
        mp.delenv("ETADESIGN_CACHE", raising=False)
        # numba's cache location is fixed when the kernels are first imported: now, here
        import etadesign.fast.kernels  # noqa: F401

        yield path
