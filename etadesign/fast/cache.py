r"""The on-disk cache of compiled models: compile once, load in every later process.

:func:`etadesign.fast.compile_system` spends seconds in sympy (substitution of the
interconnection, common subexpressions, forward-mode Jacobians, the instruction tapes) and
numba spends seconds compiling the interpreter and the solvers.  Both results are data
that do not depend on the process, so both are kept on disk:

* **the tapes** (this module): the integer code and float constants of each compiled
  program, the sparsity patterns of the Jacobians and the sizes, as one ``<key>.npz``
  (arrays only, read with ``allow_pickle=False``) and one ``<key>.json`` (sizes, the
  statistics of the compilation that produced the entry, version stamps and the checksum of
  the ``.npz``) in ``<cache>/fused/``.  Nothing is pickled and nothing read back is
  executed: a tape is data run by the interpreter, and it is checked (sizes, opcodes,
  every register index in range) before it is used;
* **the machine code** of the interpreter and the solvers: numba's own cache, in
  ``<cache>/numba/`` (:mod:`etadesign.fast.kernels`).

The key
-------
A model is looked up by a BLAKE2b digest of everything the compiled programs depend on:

* every subsystem's trace, the expressions the compilation starts from (hashed on their
  shared graph, each distinct subexpression once: type, arguments, and for atoms their exact
  ``srepr``, so a symbol's assumptions and a float's 17 significant digits count): for a
  :class:`blocks.core.Block` its states, inputs, right-hand side and outputs traced on its
  parameter *symbols* (with the parameters' names and kinds), so that its parameter values
  are not part of the key; for a subsystem written as a DAE also its algebraic unknowns,
  parameters and residuals;
* the interconnection: the subsystems' sizes and python-control's ``connect_map``,
  ``input_map`` and ``output_map``;
* the backend and whether Jacobians were generated;
* the format version of the entry, the package version, the sympy version and a digest
  of the source of the compiler, the interpreter and this module (a changed encoder or
  opcode table never meets an old tape).

The block traces exist before compilation (a :class:`~blocks.core.Block` traces its
equations when it is built, for python-control's own evaluation), so the key costs
milliseconds; on a hit no sympy work is done at all.  A subsystem that is not a Block
(the full-network plant) contributes the data its DAE form is built from, when it lists
them (``algebraic_trace_inputs()``: for the network plant its device blocks' traces, the
machines' constants and indices, the branch pattern, the options and the source of the module that
writes the DAE form; :func:`etadesign.plants.network_trace.network_trace_inputs`), so that
on a hit its DAE form is never built either (its run-time parameters and the start of the
algebraic solve come from ``algebraic_runtime()``); a subsystem that does not list them
contributes the trace of its DAE form, built for the key.

**Block parameters are not part of the key.**  The compiler keeps every numeric
parameter of a block as a run-time register (:mod:`etadesign.fast.compile`, "Run-time
parameters"): the stored tapes hold the values they were compiled with in their parameter
section, and a loaded model overwrites that section with the values of the blocks it is
loaded for.  Two closed loops that differ in a gain (``K_eta``, ``T_wo``, a limit, a set
point) are one entry, so a parameter sweep compiles once and every later value is a hit
(0.02 s for the Thevenin and the 9-bus eta loops).  Still part of the key, i.e. compiled
once per value: the structural options of a block (they select its spec), the
parameters of a block whose equations cannot be traced on symbols (none at present), and
the data of a DAE subsystem (the network plant's device blocks, machine constants and
indices: its run-time ``p`` holds only what events change, the network matrices and
in-service flags).

Location
--------
``$ETADESIGN_CACHE_DIR`` if set; otherwise the platform's user cache directory:
``$XDG_CACHE_HOME/etadesign`` (``~/.cache/etadesign`` when unset) on Linux and other
POSIX systems, ``~/Library/Caches/etadesign`` on macOS, ``%LOCALAPPDATA%\etadesign\Cache``
on Windows.  ``ETADESIGN_CACHE=0`` (or ``off``, ``false``, ``no``) switches both caches
off.  Entries are written atomically (temporary file, then rename), so concurrent
processes never read a half-written one; an unreadable, truncated, stale or inconsistent
entry is ignored, removed and rebuilt; an unwritable directory only means nothing is
stored.  The compiled models are kept under ``$ETADESIGN_CACHE_MAX_MB`` (default 500 MB;
a 9-bus model takes 0.2-0.3 MB), the least recently used removed first.
``python -m etadesign.fast.cache`` prints the location and size,
``python -m etadesign.fast.cache --clear`` empties it (or delete the directory).
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import shutil
import sys
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FORMAT_VERSION", "cache_dir", "cache_enabled", "numba_cache_dir", "tape_dir",
           "ExprHasher", "package_stamp", "load_entry", "store_entry", "remove_entry",
           "clear_cache", "cache_info", "prune"]

#: Version of the entry layout (bumped whenever the stored arrays or fields change meaning).
FORMAT_VERSION = 1
#: Environment variables: the directory, and the switch.
ENV_DIR = "ETADESIGN_CACHE_DIR"
ENV_SWITCH = "ETADESIGN_CACHE"
ENV_MAX_MB = "ETADESIGN_CACHE_MAX_MB"
#: Default bound on the compiled models kept (MB); the least recently used go first.
MAX_MB = 500.0
_OFF = {"0", "off", "false", "no"}
#: Source files whose text is part of every key (the encoder, the interpreter, the format).
_STAMPED = ("compile.py", "kernels.py", "cache.py")


# --------------------------------------------------------------------------- location
def cache_dir() -> Path:
    """The cache directory (module docstring): ``$ETADESIGN_CACHE_DIR`` or the user cache."""
    env = os.environ.get(ENV_DIR)
    if env:
        return Path(env).expanduser()
    home = Path.home()
    if sys.platform == "win32":                              # pragma: no cover - platform
        base = os.environ.get("LOCALAPPDATA")
        return (Path(base) if base else home / "AppData" / "Local") / "etadesign" / "Cache"
    if sys.platform == "darwin":                             # pragma: no cover - platform
        return home / "Library" / "Caches" / "etadesign"
    xdg = os.environ.get("XDG_CACHE_HOME")
    # the XDG specification: a relative path is invalid and ignored
    base = Path(xdg) if xdg and os.path.isabs(xdg) else home / ".cache"
    return base / "etadesign"


def cache_enabled() -> bool:
    """False when ``ETADESIGN_CACHE`` is ``0``, ``off``, ``false`` or ``no``."""
    return os.environ.get(ENV_SWITCH, "1").strip().lower() not in _OFF


def tape_dir() -> Path:
    """Directory of the compiled models (``<cache>/fused``)."""
    return cache_dir() / "fused"


def numba_cache_dir() -> Path:
    """Directory of numba's cache of the kernels (``<cache>/numba``)."""
    return cache_dir() / "numba"


# --------------------------------------------------------------------------- the key
class ExprHasher:
    """Streaming BLAKE2b digest of sympy expressions, arrays and plain values.

    Expressions are hashed on their shared graph: each distinct subexpression once (memo
    by identity), as its type and the digests of its arguments; an atom by its ``srepr``
    (exact: a Float prints its 17 significant digits, a Symbol its assumptions).  Walking
    the graph instead of the printed tree matters: the network plant's DAE form prints to
    0.76 MB but has about 800 distinct nodes.
    """

    def __init__(self) -> None:
        self._h = hashlib.blake2b(digest_size=20)
        self._memo: dict[int, tuple[bytes, Any]] = {}

    def text(self, *parts: Any) -> None:
        """Add plain values (str, int, float, bool, None, or tuples and lists of them)."""
        for p in parts:
            self._h.update(repr(p).encode())
            self._h.update(b"\x1f")

    def array(self, a: Any) -> None:
        """Add an array (dtype, shape and bytes)."""
        a = np.ascontiguousarray(a)
        self.text(str(a.dtype), a.shape)
        self._h.update(a.tobytes())

    def obj(self, value: Any) -> None:
        """Add plain data: numbers, strings, None, slices, arrays, sparse matrices,
        sequences, mappings and sets of them, sympy expressions, dataclass instances (by
        their fields) and :class:`blocks.core.Block` (by its trace).

        Raises
        ------
        TypeError
            For anything else (the caller then keys on the built trace instead).
        """
        import dataclasses

        import scipy.sparse as sps
        import sympy as sp

        from blocks.core import Block

        v = value
        if v is None or isinstance(v, (bool, int, float, complex, str, bytes, np.generic)):
            self.text(type(v).__name__, v)
        elif isinstance(v, slice):
            self.text("slice", v.start, v.stop, v.step)
        elif isinstance(v, np.ndarray):
            self.text("ndarray")
            self.array(v)
        elif sps.issparse(v):
            c = sps.csr_matrix(v)
            self.text("sparse", c.shape)
            for a in (c.indptr, c.indices, c.data):
                self.array(a)
        elif isinstance(v, Block):
            tr = v.trace
            self.text("Block", v.name, v.spec.name)
            for part in (tr.x, tr.u, tr.f, tr.g):
                self.exprs(part)
        elif isinstance(v, sp.Basic):
            self.text("sympy")
            self.exprs([v])
        elif isinstance(v, Mapping):
            items = sorted(v.items(), key=lambda kv: repr(kv[0]))
            self.text("map", len(items))
            for k, x in items:
                self.obj(k)
                self.obj(x)
        elif isinstance(v, (set, frozenset)):
            self.text("set", len(v))
            for x in sorted(v, key=repr):
                self.obj(x)
        elif isinstance(v, (list, tuple)):
            self.text(type(v).__name__, len(v))
            for x in v:
                self.obj(x)
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            self.text("dataclass", type(v).__qualname__)
            for f in dataclasses.fields(v):
                self.text(f.name)
                self.obj(getattr(v, f.name))
        else:
            raise TypeError(f"cache key: cannot hash a {type(v).__name__}")

    def exprs(self, exprs: Iterable[Any]) -> None:
        """Add a sequence of sympy expressions (or numbers, which are sympified)."""
        import sympy as sp

        digests = [self._node(sp.sympify(e)) for e in exprs]
        self.text(len(digests))
        for d in digests:
            self._h.update(d)

    def _node(self, root: Any) -> bytes:
        import sympy as sp

        # iterative post-order walk: expressions can be deeper than the recursion limit
        memo = self._memo
        stack = [root]
        while stack:
            e = stack[-1]
            if id(e) in memo:
                stack.pop()
                continue
            pending = [a for a in e.args if id(a) not in memo]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            t = type(e)
            h = hashlib.blake2b(f"{t.__module__}.{t.__qualname__}".encode(), digest_size=16)
            if e.args:
                for a in e.args:
                    h.update(memo[id(a)][0])
            else:
                h.update(sp.srepr(e).encode())
            memo[id(e)] = (h.digest(), e)      # the expression kept alive: ids stay unique
        return memo[id(root)][0]

    def hexdigest(self) -> str:
        """The key."""
        return self._h.hexdigest()


_STAMP: dict[str, Any] = {}


def package_stamp() -> dict[str, Any]:
    """Version stamp of the entries: format, package and sympy versions, source digest."""
    if not _STAMP:
        import sympy

        from etadesign import __version__

        h = hashlib.blake2b(digest_size=16)
        here = Path(__file__).resolve().parent
        for name in _STAMPED:
            h.update(name.encode())
            h.update((here / name).read_bytes())
        _STAMP.update(format=FORMAT_VERSION, etadesign=__version__, sympy=sympy.__version__,
                      source=h.hexdigest())
    return dict(_STAMP)


# --------------------------------------------------------------------------- entries
def _paths(key: str, directory: Path | None = None) -> tuple[Path, Path]:
    d = directory if directory is not None else tape_dir()
    return d / f"{key}.json", d / f"{key}.npz"


def remove_entry(key: str) -> None:
    """Delete an entry's files (missing files are fine)."""
    for p in _paths(key):
        try:
            p.unlink()
        except OSError:
            pass


def load_entry(key: str) -> tuple[dict[str, Any], dict[str, np.ndarray]] | None:
    """``(meta, arrays)`` of a stored entry, or None.

    None when there is no entry, and also when it is unreadable, truncated, written by
    another format or package version, or its arrays do not match their checksum; such an
    entry is removed (the caller compiles and stores it again).  The caller checks that
    the arrays make a valid model before using them.
    """
    meta_path, npz_path = _paths(key)
    if not meta_path.exists():
        return None
    try:
        meta = json.loads(meta_path.read_text())
        if not isinstance(meta, dict) or meta.get("key") != key \
                or meta.get("stamp") != package_stamp():
            raise ValueError("stale or foreign entry")
        raw = npz_path.read_bytes()
        if hashlib.blake2b(raw, digest_size=20).hexdigest() != meta.get("checksum"):
            raise ValueError("checksum mismatch")
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            # copies: arrays read from a zip member are read-only, and numba would compile
            # every kernel a second time for read-only arguments
            arrays = {k: np.array(z[k]) for k in z.files}
    except (OSError, ValueError, TypeError, KeyError, EOFError, zipfile.BadZipFile):
        # a damaged json is a ValueError, a damaged archive a BadZipFile or ValueError
        remove_entry(key)
        return None
    try:
        os.utime(meta_path)                  # recently used: the last to be pruned
    except OSError:
        pass
    return meta, arrays


def _max_bytes() -> float:
    try:
        mb = float(os.environ.get(ENV_MAX_MB, MAX_MB))
    except ValueError:
        mb = MAX_MB
    return max(mb, 0.0) * 1e6


def prune(max_bytes: float | None = None) -> int:
    """Remove the least recently used models until they take at most ``max_bytes``
    (default ``$ETADESIGN_CACHE_MAX_MB`` MB, else ``MAX_MB``); returns how many."""
    limit = _max_bytes() if max_bytes is None else max_bytes
    d = tape_dir()
    entries = []
    for meta in d.glob("*.json"):
        try:
            size = meta.stat().st_size + (d / f"{meta.stem}.npz").stat().st_size
            entries.append((meta.stat().st_mtime, size, meta.stem))
        except OSError:
            continue
    total = sum(e[1] for e in entries)
    removed = 0
    for _, size, key in sorted(entries):
        if total <= limit:
            break
        remove_entry(key)
        total -= size
        removed += 1
    return removed


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def store_entry(key: str, meta: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> bool:
    """Write an entry atomically (arrays first, then the metadata that validates them).

    Returns False, and leaves the cache as it was, if the directory cannot be written.
    """
    meta_path, npz_path = _paths(key)
    buf = io.BytesIO()
    np.savez(buf, **{k: np.ascontiguousarray(v) for k, v in arrays.items()})
    raw = buf.getvalue()
    doc = dict(meta)
    doc.update(key=key, stamp=package_stamp(),
               checksum=hashlib.blake2b(raw, digest_size=20).hexdigest())
    try:
        meta_path.parent.mkdir(parents=True, exist_ok=True)
        _atomic_write(npz_path, raw)
        _atomic_write(meta_path, (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode())
    except OSError:
        return False
    prune()
    return True


# --------------------------------------------------------------------------- maintenance
def cache_info() -> dict[str, Any]:
    """Location, number of compiled models and size in bytes of the cache."""
    root = cache_dir()
    files = [p for p in root.rglob("*") if p.is_file()] if root.exists() else []
    return {"directory": str(root), "enabled": cache_enabled(),
            "models": len(list(tape_dir().glob("*.json"))) if tape_dir().exists() else 0,
            "files": len(files), "bytes": sum(p.stat().st_size for p in files)}


def clear_cache() -> int:
    """Delete the compiled models and numba's kernels; returns the number of files removed.

    Only the ``fused`` and ``numba`` subdirectories are removed (the directory may be
    shared through ``$ETADESIGN_CACHE_DIR``).
    """
    n = 0
    for sub in (tape_dir(), numba_cache_dir()):
        if sub.exists():
            n += sum(1 for p in sub.rglob("*") if p.is_file())
            shutil.rmtree(sub, ignore_errors=True)
    return n


def main(argv: list[str] | None = None) -> int:
    """``python -m etadesign.fast.cache [--clear]``: show (or empty) the cache."""
    parser = argparse.ArgumentParser(prog="python -m etadesign.fast.cache",
                                     description="Show or clear the compiled-model cache.")
    parser.add_argument("--clear", action="store_true", help="delete every cached entry")
    args = parser.parse_args(argv)
    if args.clear:
        n = clear_cache()
        print(f"removed {n} file(s) from {cache_dir()}")
        return 0
    info = cache_info()
    state = "on" if info["enabled"] else f"off ({ENV_SWITCH}={os.environ.get(ENV_SWITCH)})"
    print(f"{info['directory']}: {info['models']} compiled model(s), {info['files']} file(s), "
          f"{info['bytes'] / 1e6:.2f} MB; cache {state}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
