"""The on-disk cache of compiled models and the module-level numba kernels.

References: a fresh compilation of the same interconnection (``cache=False``), which a
loaded model must reproduce bit for bit; python-control's own evaluation of the loop after
a parameter change (no stale entry may answer for it); one-instruction tapes against
Python's ``math`` for every opcode of the interpreter.  Every test writes into its own
``tmp_path`` (and the session's cache directory is a temporary one, ``tests/conftest.py``).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from functools import cache
from pathlib import Path

import control as ct
import numpy as np
import pytest

from blocks.filters import lag
from etadesign.fast import cache as disk
from etadesign.fast import compile_system, model_key, numba_available
from etadesign.fast.compile import HEADER, OPS, WIDTH, check_tape
from etadesign.ibr import IBRConfig, build_closed_loop
from etadesign.plants import thevenin_plant

pytestmark = pytest.mark.skipif(not numba_available(), reason="the cache serves the numba tapes")


@cache
def _loop():
    return build_closed_loop(thevenin_plant(), IBRConfig(control="eta"))


T_F, T_G, K_G = 0.2, 0.5, 2.0


def _chain():
    """Two lags in series: dx_f/dt = (u - x_f)/T_f, dx_g/dt = (K_g x_f - x_g)/T_g, y = x_g."""
    return ct.interconnect([lag(name="f", T=T_F), lag(name="g", T=T_G, K=K_G)],
                           connections=[["g.u", "f.y"]], inplist=["f.u"], inputs=["u"],
                           outlist=["g.y"], outputs=["y"])


def _chain_ok(fs) -> bool:
    """The chain's compiled rhs, output and Jacobian against their closed forms."""
    x, u = np.array([0.3, -0.7]), np.array([1.1])
    f = [(u[0] - x[0]) / T_F, (K_G * x[0] - x[1]) / T_G]
    A = [[-1 / T_F, 0.0], [K_G / T_G, -1 / T_G]]
    return (np.allclose(fs.rhs(x, u), f, rtol=1e-15, atol=0) and fs.out(x, u)[0] == x[1]
            and np.allclose(fs.jac_x(x, u), A, rtol=1e-15, atol=0))


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("ETADESIGN_CACHE_DIR", str(d))
    monkeypatch.delenv("ETADESIGN_CACHE", raising=False)
    return d


def _points(cl, n: int, seed: int):
    rng = np.random.default_rng(seed)
    return [(cl.x0 + 0.05 * np.maximum(np.abs(cl.x0), 1.0) * rng.standard_normal(cl.x0.size),
             cl.u0 + rng.uniform(-0.2, 0.2, cl.sys.ninputs)) for _ in range(n)]


def _evaluations(fs, pts) -> np.ndarray:
    return np.concatenate([np.concatenate([fs.rhs(x, u), fs.out(x, u), fs.jac_x(x, u).ravel(),
                                           fs.jac_u(x, u).ravel()]) for x, u in pts])


def _digest(exprs) -> str:
    """Structural digest (on the shared graph: printing the trees would take minutes)."""
    h = disk.ExprHasher()
    h.exprs(exprs)
    return h.hexdigest()


def _entry_files(d: Path, key: str) -> tuple[Path, Path]:
    return d / "fused" / f"{key}.json", d / "fused" / f"{key}.npz"


# --------------------------------------------------------------------------- round trip
def test_loaded_model_equals_a_fresh_compilation_bitwise(cache_dir):
    cl = _loop()
    fresh = compile_system(cl.sys)                    # compiled here, and stored
    loaded = compile_system(cl.sys)
    assert (fresh.stats.cache, loaded.stats.cache) == ("miss", "hit")
    assert loaded.stats.key == fresh.stats.key == model_key(cl.sys)
    assert fresh.stats.t_substitute > 0 and fresh.stats.t_cse > 0
    assert loaded.stats.t_substitute == loaded.stats.t_cse == loaded.stats.t_jacobian == 0.0
    assert loaded.stats.n_ops_jac == fresh.stats.n_ops_jac > 0
    # same programs, same patterns, same numbers
    assert set(loaded.tapes) == set(fresh.tapes) == {"rhs", "out", "sig", "jac", "jac_p"}
    for k, (code, consts) in fresh.tapes.items():
        np.testing.assert_array_equal(loaded.tapes[k][0], code)
        np.testing.assert_array_equal(loaded.tapes[k][1], consts)
    assert (loaded.jac_pattern_x != fresh.jac_pattern_x).nnz == 0
    assert (loaded.jac_pattern_u != fresh.jac_pattern_u).nnz == 0
    pts = _points(cl, 20, seed=11)
    np.testing.assert_array_equal(_evaluations(loaded, pts), _evaluations(fresh, pts))
    X = np.column_stack([x for x, _ in pts])
    U = np.column_stack([u for _, u in pts])
    np.testing.assert_array_equal(loaded.out_many(X, U), fresh.out_many(X, U))
    # the symbolic form stays available on a loaded model (built on first access)
    assert _digest(loaded.f_expr) == _digest(fresh.f_expr)
    assert _digest(loaded.y_expr) == _digest(fresh.y_expr)


def test_loaded_network_model_equals_the_fresh_one_bitwise():
    """The 9-bus eta loop (a DAE): tapes, patterns, parameters, start and evaluations.

    The fresh model is shared with the network tests, which evaluate it: the solver's buffer
    ``w = (u, z, p, ok)`` then holds the last evaluation's input, iterate and flag, and its
    factors are those of the last point -- history by design (the warm start), not what the
    cache stores.  Compared are what both models are given (the parameters ``p``, the restart
    point) and their evaluations from the same start.
    """
    from .test_network_fused import _loop as network_loop

    cl, fresh = network_loop("eta")          # shared with the network tests (compiled once)
    loaded = compile_system(cl.sys)
    assert loaded.stats.cache == "hit" and loaded.stats.key == model_key(cl.sys)
    assert set(loaded.tapes) == set(fresh.tapes) == {"rhs", "out", "sig", "jac", "jac_p",
                                                     "alg", "alg_z", "alg_jac"}
    for k, (code, consts) in fresh.tapes.items():
        np.testing.assert_array_equal(loaded.tapes[k][0], code)
        np.testing.assert_array_equal(loaded.tapes[k][1], consts)
    for k, p in fresh.algebraic.patterns.items():
        assert (loaded.algebraic.patterns[k] != p).nnz == 0, k
    fa, la = fresh.algebraic, loaded.algebraic
    assert (la.nu, la.nz, la.ok_idx, la.lu_kind) == (fa.nu, fa.nz, fa.ok_idx, fa.lu_kind)
    p_part = slice(fa.nu + fa.nz, fa.ok_idx)
    np.testing.assert_array_equal(la.w[p_part], fa.w[p_part])      # the plant's parameters
    np.testing.assert_array_equal(la.z_start, fa.z_start)
    # a loaded model starts where a compilation starts: at the restart point, nothing solved
    np.testing.assert_array_equal(la.w[la.z_off:la.z_off + la.nz], la.z_start)
    assert la.solver_stats()["solves"] == 0
    for x, u in _points(cl, 4, seed=12):
        vals = []
        for fs in (fresh, loaded):
            # the same Newton start for both: the restart point, and no chord step on the
            # factors of an earlier point (the solve depends on its history below 1e-12;
            # reseeding alone keeps those factors, tests/fast/test_network_fused.py)
            fs.refresh_parameters(reseed=True)
            fs.algebraic.chord[:] = False
            vals.append(np.concatenate([fs.rhs(x, u), fs.out(x, u), fs.jac_x(x, u).ravel()]))
        np.testing.assert_array_equal(vals[1], vals[0])
    fresh.refresh_parameters(reseed=True)


def test_loaded_model_prints_its_source(cache_dir):
    sys_ = _chain()
    fresh = compile_system(sys_)
    loaded = compile_system(sys_)
    assert loaded.stats.cache == "hit" and _chain_ok(loaded)
    assert loaded.sources == fresh.sources and "def fused_rhs(x, u, out):" in loaded.sources["rhs"]


def test_parameter_values_are_not_in_the_key_and_a_loaded_model_honours_them(cache_dir):
    """Block parameters are run-time registers: one entry serves every value, and a model
    loaded from it (a fresh load, nothing kept in memory) evaluates at the current values."""
    cl = _loop()
    eta = next(s for s in cl.sys.syslist if s.name == "eta")
    base = compile_system(cl.sys)
    k0 = eta.values["K_eta"]
    x, u = _points(cl, 1, seed=3)[0]
    try:
        eta.set_parameters(K_eta=2.0 * k0)
        assert model_key(cl.sys) == base.stats.key
        changed = compile_system(cl.sys)
        assert changed.stats.cache == "hit" and changed.param_values["eta.K_eta"] == 2.0 * k0
        ref = cl.sys._rhs(0.0, x, u)                        # python-control, new K_eta
        assert np.max(np.abs(changed.rhs(x, u) - ref)) <= 1e-10 * np.max(np.abs(ref))
        assert np.max(np.abs(base.rhs(x, u) - ref)) > 1e-6 * np.max(np.abs(ref))
        # and with_params on the loaded model goes back to the stored values exactly
        back = changed.with_params({"eta.K_eta": k0})
        np.testing.assert_array_equal(back.rhs(x, u), base.rhs(x, u))
    finally:
        eta.set_parameters(K_eta=k0)
    again = compile_system(cl.sys)
    assert again.stats.cache == "hit" and again.stats.key == base.stats.key
    np.testing.assert_array_equal(again.rhs(x, u), base.rhs(x, u))


def test_connections_backend_and_jacobian_flag_are_part_of_the_key():
    cl = _loop()
    k = model_key(cl.sys)
    assert model_key(cl.sys, jacobian=False) != k
    opened = cl.interconnect(drop={("eta.v_k_d", "plant.v_k_d")}, name="opened")
    assert opened.nstates == cl.sys.nstates and model_key(opened) != k


# --------------------------------------------------------------------------- damage
@pytest.mark.parametrize("damage", ["truncate_npz", "flip_npz", "garbage_json", "stale_stamp",
                                    "bad_register", "missing_npz"])
def test_damaged_entry_is_ignored_and_rebuilt(cache_dir, damage):
    sys_ = _chain()
    first = compile_system(sys_)
    assert first.stats.cache == "miss"
    meta_path, npz_path = _entry_files(cache_dir, first.stats.key)
    raw = npz_path.read_bytes()
    if damage == "truncate_npz":
        npz_path.write_bytes(raw[: len(raw) // 2])
    elif damage == "flip_npz":
        b = bytearray(raw)
        b[len(b) // 2] ^= 0xFF
        npz_path.write_bytes(bytes(b))
    elif damage == "garbage_json":
        meta_path.write_text("{not json")
    elif damage == "stale_stamp":
        meta = json.loads(meta_path.read_text())
        meta["stamp"]["etadesign"] = "0.0.0-other"
        meta_path.write_text(json.dumps(meta))
    elif damage == "missing_npz":
        npz_path.unlink()
    else:   # a register out of range with a valid checksum: only the tape check sees it
        meta, arrays = disk.load_entry(first.stats.key)
        code = arrays["rhs.code"].copy()
        code[HEADER + int(code[1]) + 2 + 2] = int(code[0]) + 1000    # operand a of instr 0
        arrays["rhs.code"] = code
        assert disk.store_entry(first.stats.key, meta, arrays)
    rebuilt = compile_system(sys_)
    assert rebuilt.stats.cache == "miss" and _chain_ok(rebuilt)
    hit = compile_system(sys_)                         # the rebuilt entry is whole again
    assert hit.stats.cache == "hit" and _chain_ok(hit)


def test_check_tape_rejects_malformed_tapes():
    code = np.array([4, 1, 1, 3, 1, 1, 1, 3, 0, 1, 2], dtype=np.int32)   # r3 = r0 + r1 ... (c0)
    consts = np.array([2.0])
    check_tape(code, consts, nx=1, nu=1, nout=1)
    bad = {
        "dtype": (code.astype(np.int64), consts),
        "length": (code[:-1], consts),
        "outputs": (code, consts, 2),
        "opcode": (_with(code, HEADER + 1 + 2, len(OPS)), consts),
        "destination": (_with(code, HEADER + 1 + 2 + 1, 1), consts),
        "operand": (_with(code, HEADER + 1 + 2 + 3, 4), consts),
        "output register": (_with(code, HEADER, -1), consts),
        "sizes": (_with(code, HEADER + 1, 2), consts),
    }
    for name, (c, k, *n) in bad.items():
        with pytest.raises(ValueError, match="tape"):
            check_tape(c, k, nx=1, nu=1, nout=n[0] if n else 1)
            pytest.fail(f"accepted a tape with a bad {name}")


def _with(code: np.ndarray, i: int, v: int) -> np.ndarray:
    c = code.copy()
    c[i] = v
    return c


# --------------------------------------------------------------------------- location
def test_cache_directory_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv("ETADESIGN_CACHE_DIR", str(tmp_path / "mine"))
    assert disk.cache_dir() == tmp_path / "mine"
    assert disk.tape_dir() == tmp_path / "mine" / "fused"
    monkeypatch.delenv("ETADESIGN_CACHE_DIR")
    if sys.platform.startswith(("win", "darwin")):
        return
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert disk.cache_dir() == tmp_path / "xdg" / "etadesign"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/dir")            # invalid per XDG: ignored
    assert disk.cache_dir() == Path.home() / ".cache" / "etadesign"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert disk.cache_dir() == Path.home() / ".cache" / "etadesign"


def test_entries_go_to_the_configured_directory_and_the_switch_turns_it_off(cache_dir,
                                                                           monkeypatch):
    sys_ = _chain()
    fs = compile_system(sys_)
    meta_path, npz_path = _entry_files(cache_dir, fs.stats.key)
    assert meta_path.exists() and npz_path.exists()
    meta = json.loads(meta_path.read_text())
    assert meta["stamp"] == disk.package_stamp() and meta["sizes"]["nx"] == 2
    assert disk.cache_info()["models"] == 1 and _chain_ok(fs)
    assert disk.clear_cache() >= 2 and not meta_path.exists()
    monkeypatch.setenv("ETADESIGN_CACHE", "0")
    off = compile_system(sys_)
    assert off.stats.cache == "off" and not (cache_dir / "fused").exists()
    monkeypatch.delenv("ETADESIGN_CACHE")
    assert _chain_ok(off)
    assert compile_system(sys_, cache=False).stats.cache == "off"
    with pytest.raises(TypeError, match="cache"):
        compile_system(sys_, cache="yes")


def test_unwritable_directory_only_skips_storing(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("ETADESIGN_CACHE_DIR", str(blocker))
    sys_ = _chain()
    fs = compile_system(sys_)
    assert fs.stats.cache == "unwritable" and _chain_ok(fs)


def test_the_suite_writes_no_cache_into_the_home_directory(isolated_cache_dir):
    from etadesign.fast import kernels

    home = Path.home().resolve()
    assert disk.cache_dir().resolve() == isolated_cache_dir.resolve()
    assert home not in isolated_cache_dir.resolve().parents
    import numba

    if not numba.config.CACHE_DIR:                   # ours, not the user's NUMBA_CACHE_DIR
        loc = kernels.numba_cache_location()
        assert loc is not None and Path(loc).resolve() == (isolated_cache_dir
                                                           / "numba").resolve()


# --------------------------------------------------------------------------- the interpreter
_REFERENCE = {
    "mul": lambda a, b, c: a * b, "add": lambda a, b, c: a + b,
    "fma": lambda a, b, c: a * b + c, "sub": lambda a, b, c: a - b,
    "div": lambda a, b, c: a / b, "neg": lambda a, b, c: -a,
    "sqrt": lambda a, b, c: math.sqrt(a), "select": lambda a, b, c: b if a != 0 else c,
    "sin": lambda a, b, c: math.sin(a), "cos": lambda a, b, c: math.cos(a),
    "le": lambda a, b, c: float(a <= b), "lt": lambda a, b, c: float(a < b),
    "pow": lambda a, b, c: a ** b, "exp": lambda a, b, c: math.exp(a),
    "log": lambda a, b, c: math.log(a), "atan2": lambda a, b, c: math.atan2(a, b),
    "abs": lambda a, b, c: abs(a), "tan": lambda a, b, c: math.tan(a),
    "eq": lambda a, b, c: float(a == b), "ne": lambda a, b, c: float(a != b),
    "and": lambda a, b, c: float(a != 0 and b != 0),
    "or": lambda a, b, c: float(a != 0 or b != 0), "not": lambda a, b, c: float(a == 0),
    "sign": lambda a, b, c: 0.0 if a == 0 else math.copysign(1.0, a),
    "asin": lambda a, b, c: math.asin(a), "acos": lambda a, b, c: math.acos(a),
    "atan": lambda a, b, c: math.atan(a), "sinh": lambda a, b, c: math.sinh(a),
    "cosh": lambda a, b, c: math.cosh(a), "tanh": lambda a, b, c: math.tanh(a),
    "floor": lambda a, b, c: float(math.floor(a)), "ceil": lambda a, b, c: float(math.ceil(a)),
    "min": lambda a, b, c: min(a, b), "max": lambda a, b, c: max(a, b),
}


def test_every_opcode_of_the_interpreter_against_math():
    from etadesign.fast.kernels import tape_vm

    assert set(_REFERENCE) == set(OPS)
    rng = np.random.default_rng(2)
    for k, name in enumerate(OPS):
        # one instruction r3 = op(r0, r1, r2) over three inputs, the output r3
        code = np.array([4, 1, 1, 3, 0, 3, k, 3, 0, 1, 2], dtype=np.int32)
        check_tape(code, np.zeros(0), nx=0, nu=3, nout=1)
        for _ in range(20):
            a, b, c = rng.uniform(0.05, 0.95, 3) * rng.choice([-1.0, 1.0], 3)
            if name in ("sqrt", "log", "pow"):
                a = abs(a)
            if name in ("eq", "ne", "and", "or", "not", "select") and rng.random() < 0.4:
                a = 0.0 if name != "eq" else b
            out = np.empty(1)
            tape_vm(code, np.zeros(0), np.zeros(0), np.array([a, b, c]), out)
            assert out[0] == _REFERENCE[name](a, b, c), (name, a, b, c)
    assert WIDTH == 5


# --------------------------------------------------------------------------- processes
@pytest.mark.slow
def test_a_second_process_only_loads(tmp_path):
    script = ("from etadesign.ibr import IBRConfig, build_closed_loop\n"
              "from etadesign.plants import thevenin_plant\n"
              "from etadesign.fast import compile_system\n"
              "fs = compile_system(build_closed_loop(thevenin_plant(), IBRConfig()).sys)\n"
              "print(fs.stats.cache, fs.stats.t_substitute, fs.stats.t_backend)\n")
    env = {**os.environ, "ETADESIGN_CACHE_DIR": str(tmp_path)}
    env.pop("NUMBA_CACHE_DIR", None)
    runs = [subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                           text=True, check=True).stdout.split() for _ in range(2)]
    assert runs[0][0] == "miss" and runs[1][0] == "hit" and float(runs[1][1]) == 0.0
    # the kernels came from numba's cache: far less than compiling them (2-5 s)
    assert float(runs[1][2]) < 0.25 * float(runs[0][2])


# --------------------------------------------------------------------------- the network plant
class _Recorder:
    """Attribute access log of an object (and of the machine slots of a plant)."""

    def __init__(self, obj, log: set, prefix: str = "") -> None:
        object.__setattr__(self, "_obj", obj)
        object.__setattr__(self, "_log", log)
        object.__setattr__(self, "_prefix", prefix)

    def __getattr__(self, name: str):
        self._log.add(self._prefix + name)
        value = getattr(self._obj, name)
        if name == "_slots":
            return [_Recorder(s, self._log, "slot.") for s in value]
        return value


def test_network_key_lists_everything_its_dae_form_reads():
    from etadesign.plants import network_trace as nt
    from etadesign.plants import wscc9_plant

    plant = wscc9_plant()
    log: set[str] = set()
    nt.network_trace(_Recorder(plant, log))
    plant_read = {n for n in log if not n.startswith("slot.")}
    slot_read = {n[5:] for n in log if n.startswith("slot.")}
    assert plant_read <= set(nt.TRACE_PLANT_FIELDS) | set(nt.TRACE_PLANT_METHODS), \
        plant_read - set(nt.TRACE_PLANT_FIELDS) - set(nt.TRACE_PLANT_METHODS)
    assert slot_read <= set(nt.TRACE_SLOT_FIELDS), slot_read - set(nt.TRACE_SLOT_FIELDS)
    assert "_slots" in plant_read and "block" in slot_read
    # and nothing listed that it does not read (the 9-bus plant has every kind of device)
    assert set(nt.TRACE_PLANT_FIELDS) <= plant_read, set(nt.TRACE_PLANT_FIELDS) - plant_read
    assert set(nt.TRACE_SLOT_FIELDS) == slot_read, set(nt.TRACE_SLOT_FIELDS) - slot_read


def _trace_digest(plant) -> str:
    tr = plant.algebraic_trace()
    h = disk.ExprHasher()
    for part in (tr.x, tr.u, tr.f, tr.g, tr.z, tr.p, [tr.ok], tr.h):
        h.exprs(part)
    return h.hexdigest()


def test_network_plant_is_keyed_without_building_its_dae_form():
    from etadesign.plants import wscc9_plant

    cl = build_closed_loop(wscc9_plant(), IBRConfig(control="eta"))
    plant = cl.sys.syslist[0]
    k = model_key(cl.sys)
    # the key is computed from the form's inputs; the plant's own numeric evaluation is
    # generated from its DAE form, so that form exists (built once, with the plant)
    assert getattr(plant, "_algebraic_trace", None) is not None
    twin = wscc9_plant()
    assert twin.algebraic_trace_inputs is not None
    variants = [plant, twin, wscc9_plant(x_over_r=10.0), wscc9_plant(agc=False)]
    keys = []
    for p in variants:
        h = disk.ExprHasher()
        h.obj(p.algebraic_trace_inputs())
        keys.append(h.hexdigest())
    digests = [_trace_digest(p) for p in variants]
    # equal keys exactly where the DAE forms are equal
    for i in range(len(variants)):
        for j in range(len(variants)):
            assert (keys[i] == keys[j]) == (digests[i] == digests[j]), (i, j)
    assert keys[0] == keys[1] and keys[0] != keys[3]
    assert model_key(cl.sys) == k                                 # built or not: same key


def test_prune_removes_the_least_recently_used_first(cache_dir):
    sizes = []
    for i, key in enumerate(("a" * 40, "b" * 40, "c" * 40)):
        assert disk.store_entry(key, {"i": i}, {"v": np.arange(1000.0)})
        meta, npz = _entry_files(cache_dir, key)
        os.utime(meta, (1000.0 + i, 1000.0 + i))
        sizes.append(meta.stat().st_size + npz.stat().st_size)
    assert disk.load_entry("a" * 40) is not None          # a read makes "a" the most recent
    assert disk.prune(max_bytes=sizes[0] + sizes[2] + 1) == 1
    assert disk.load_entry("b" * 40) is None
    assert disk.load_entry("a" * 40) is not None and disk.load_entry("c" * 40) is not None
