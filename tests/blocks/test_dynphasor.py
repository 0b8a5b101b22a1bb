"""Dynamic-phasor devices against closed forms: the dq images of the circuit modes, the
phasor steady state, and the algebraic form (singular limit) against the dynamic equilibrium.

Jacobians are exact (sympy, from each block's trace); the devices are linear, so the
equilibria are one linear solve.  A small helper wires the blocks the way the network builder
does (each input replaced by the sum of the outputs feeding it).
"""

import numpy as np
import pytest
import sympy as sp

from blocks.dynphasor import (
    flow_variables,
    load_impedance,
    pi_section,
    rl_branch,
    rl_load,
    shunt_capacitor,
    transformer,
)
from blocks.outer import OMEGA_O

W = OMEGA_O
REL = 1e-9       # eigenvalues against their closed forms (relative)
TOL = 1e-12      # steady states against the phasor solution (absolute, pu)


# --------------------------------------------------------------------------- helpers
def _wire(blocks, wiring):
    """Substituted equations of interconnected device blocks.

    ``wiring[(blk, stem)]`` is a complex constant or a list of ``(sign, blk, stem)`` outputs
    feeding the (d, q) input pair ``stem``.  Every symbol is renamed ``<blk>.<name>``.  Returns
    (state or unknown symbols, rates or residuals) with every non-flow input replaced.
    """
    ren, outs = {}, {}
    for name, b in blocks.items():
        tr = b.trace
        ren[name] = {s: sp.Symbol(f"{name}.{s.name}", real=True) for s in tr.x + tr.u}
        outs[name] = {k: sp.sympify(e).xreplace(ren[name])
                      for k, e in zip(b.output_labels, tr.g, strict=True)}
    subs = {}
    for (name, stem), src in wiring.items():
        for k, ax in enumerate("dq"):
            if isinstance(src, (int, float, complex)):
                val = (complex(src).real, complex(src).imag)[k]
            else:
                val = sum(s * outs[o][f"{st}_{ax}"] for s, o, st in src)
            subs[sp.Symbol(f"{name}.{stem}_{ax}", real=True)] = val
    xs, eqs = [], []
    for name, b in blocks.items():
        tr = b.trace
        if b.nstates:
            xs += [ren[name][s] for s in tr.x]
            eqs += [sp.sympify(e).xreplace(ren[name]) for e in tr.f]
        else:
            xs += [sp.Symbol(f"{name}.{n}", real=True) for n in flow_variables(b)]
            eqs += [outs[name][f"r_{n}"] for n in flow_variables(b)]
    for _ in range(len(blocks) + 1):   # outputs feeding inputs: substitute to a fixed point
        eqs = [e.xreplace(subs) for e in eqs]
    return xs, eqs


def _jac(xs, eqs):
    """Exact Jacobian of linear equations."""
    return np.array(sp.Matrix(eqs).jacobian(xs), dtype=float)


def _linear(xs, eqs):
    """(J, e0) of affine equations e = J x + e0 (exact)."""
    J = _jac(xs, eqs)
    e0 = np.array([float(e.xreplace({x: 0 for x in xs})) for e in eqs])
    return J, e0


def _solve(xs, eqs):
    """Solution of the affine equations by name ``<blk>.<signal>``."""
    J, e0 = _linear(xs, eqs)
    return dict(zip(map(str, xs), np.linalg.solve(J, -e0), strict=True))


def _cx(sol, stem):
    return complex(sol[f"{stem}_d"], sol[f"{stem}_q"])


def _eig_match(got, expected, rel=REL):
    got = np.sort_complex(np.asarray(got, complex))
    expected = np.sort_complex(np.asarray(expected, complex))
    assert got.shape == expected.shape
    # pair each expected root with its nearest computed one
    for z in expected:
        k = np.argmin(np.abs(got - z))
        assert abs(got[k] - z) <= rel * abs(z), (got, expected)
        got = np.delete(got, k)


# --------------------------------------------------------------------------- RL branch
@pytest.mark.parametrize("R,X", [(0.01, 0.085), (0.039, 0.17), (0.0, 0.0625), (0.5, 0.1)])
def test_rl_branch_modes_are_the_dc_mode_seen_at_plus_minus_omega_o(R, X):
    b = rl_branch(R=R, X=X)
    A = _jac(b.trace.x, b.trace.f)
    _eig_match(np.linalg.eigvals(A), [-R * W / X + 1j * W, -R * W / X - 1j * W])


@pytest.mark.parametrize("R,X", [(0.01, 0.085), (0.0, 0.0625)])
def test_rl_branch_steady_state_is_the_phasor_and_the_algebraic_solution(R, X):
    v_a, v_b = 1.04 * np.exp(0.16j), 1.01 * np.exp(-0.07j)
    wiring = {("br", "v_a"): v_a, ("br", "v_b"): v_b}
    dyn = _solve(*_wire({"br": rl_branch(R=R, X=X)}, wiring))
    alg = _solve(*_wire({"br": rl_branch(R=R, X=X, form="algebraic")}, wiring))
    phasor = (v_a - v_b) / complex(R, X)
    assert abs(_cx(dyn, "br.i") - phasor) < TOL
    assert abs(_cx(alg, "br.i") - _cx(dyn, "br.i")) < TOL


# --------------------------------------------------------------------------- RLC, open end
def _fed_line(R, X, B, form="dynamic"):
    blocks = {"br": rl_branch(R=R, X=X, form=form), "end": shunt_capacitor(B=B, form=form)}
    wiring = {("br", "v_a"): 1.02 * np.exp(0.1j), ("br", "v_b"): [(1, "end", "v")],
              ("end", "i_in"): [(1, "br", "i")]}
    return blocks, wiring


@pytest.mark.parametrize("R,X,B", [(0.01, 0.085, 0.088), (0.039, 0.17, 0.179),
                                   (0.0, 0.072, 0.0745), (0.6, 0.1, 0.3)])
def test_series_rl_with_shunt_c_at_the_open_end_matches_the_rlc_modes_shifted(R, X, B):
    """L C s^2 + R C s + 1 = 0, i.e. s = -R w/(2X) +- w sqrt(R^2/(4X^2) - 1/(XB)), each
    root seen at -+ j w in dq (the last case is overdamped: two real roots)."""
    xs, eqs = _wire(*_fed_line(R, X, B))
    A = _jac(xs, eqs)
    lam = [W * (-R / (2 * X) + s * np.sqrt(complex(R**2 / (4 * X**2) - 1 / (X * B))))
           for s in (1, -1)]
    # a conjugate pair yields each dq image twice over (lam and its conjugate): keep the
    # four distinct values sigma +- j(omega_d +- omega_o)
    expected = [lam[0] - 1j * W, lam[1] - 1j * W, np.conj(lam[0]) + 1j * W,
                np.conj(lam[1]) + 1j * W]
    _eig_match(np.linalg.eigvals(A), expected)


@pytest.mark.parametrize("R,X,B", [(0.01, 0.085, 0.088), (0.6, 0.1, 0.3)])
def test_open_ended_line_steady_state_is_the_phasor_divider(R, X, B):
    blocks, wiring = _fed_line(R, X, B)
    dyn = _solve(*_wire(blocks, wiring))
    alg = _solve(*_wire(*_fed_line(R, X, B, form="algebraic")))
    v_s = wiring[("br", "v_a")]
    v_end = v_s / (1 + complex(R, X) * 1j * B)          # Ferranti rise of the open end
    assert abs(_cx(dyn, "end.v") - v_end) < TOL
    assert abs(_cx(dyn, "br.i") - 1j * B * v_end) < TOL
    for k in dyn:
        assert abs(alg[k] - dyn[k]) < TOL


# --------------------------------------------------------------------------- pi section
@pytest.mark.parametrize("R,X,B", [(0.01, 0.085, 0.176), (0.032, 0.161, 0.306),
                                   (0.4, 0.05, 0.5)])
def test_pi_section_open_at_both_ends(R, X, B):
    """Two C/2 in series with the RL: L s^2 + R s + 4/C = 0, plus the charge-sum mode s = 0;
    every mode seen at -+ j w."""
    b = pi_section(R=R, X=X, B=B)
    A = _jac(b.trace.x, b.trace.f)
    L, C = X / W, B / W
    disc = np.sqrt(complex(R**2 - 16 * L / C))
    lam = [(-R + disc) / (2 * L), (-R - disc) / (2 * L)]
    expected = [lam[0] - 1j * W, lam[1] - 1j * W, np.conj(lam[0]) + 1j * W,
                np.conj(lam[1]) + 1j * W, 1j * W, -1j * W]
    _eig_match(np.linalg.eigvals(A), expected)


def test_pi_section_steady_state_is_its_admittance_matrix_solution():
    R, X, B = 0.017, 0.092, 0.158
    i_a, i_b = 0.8 - 0.3j, -0.75 + 0.2j
    wiring = {("pi", "i_a"): i_a, ("pi", "i_b"): i_b}
    dyn = _solve(*_wire({"pi": pi_section(R=R, X=X, B=B)}, wiring))
    alg = _solve(*_wire({"pi": pi_section(R=R, X=X, B=B, form="algebraic")}, wiring))
    y = 1 / complex(R, X)
    Y = np.array([[y + 0.5j * B, -y], [-y, y + 0.5j * B]])
    v = np.linalg.solve(Y, [i_a, i_b])
    assert abs(_cx(dyn, "pi.v_a") - v[0]) < TOL and abs(_cx(dyn, "pi.v_b") - v[1]) < TOL
    assert abs(_cx(dyn, "pi.i") - y * (v[0] - v[1])) < TOL
    for k in dyn:
        assert abs(alg[k] - dyn[k]) < TOL


# --------------------------------------------------------------------------- transformer
@pytest.mark.parametrize("tap,shift", [(1.0, 0.0), (1.05, 0.0), (0.95, -0.1)])
def test_transformer_steady_state_is_matpower_branch_admittance(tap, shift):
    R, X = 0.002, 0.0625
    v_a, v_b = 1.025 * np.exp(0.16j), 1.026 * np.exp(0.065j)
    wiring = {("t", "v_a"): v_a, ("t", "v_b"): v_b}
    blk = transformer(R=R, X=X, tap=tap, shift=shift)
    xs, eqs = _wire({"t": blk}, wiring)
    dyn = _solve(xs, eqs)
    y, t = 1 / complex(R, X), tap * np.exp(1j * shift)
    Y = np.array([[y / abs(t) ** 2, -y / np.conj(t)], [-y / t, y]])
    i_inj = Y @ [v_a, v_b]                               # currents drawn from a and b
    g = dict(zip(blk.output_labels, blk.trace.g, strict=True))
    sub = dict(zip(blk.trace.x, (dyn["t.i_d"], dyn["t.i_q"]), strict=True))
    sub.update(zip(blk.trace.u, (v_a.real, v_a.imag, v_b.real, v_b.imag), strict=True))
    i_a = complex(float(g["i_a_d"].xreplace(sub)), float(g["i_a_q"].xreplace(sub)))
    i_b = complex(float(g["i_b_d"].xreplace(sub)), float(g["i_b_q"].xreplace(sub)))
    assert abs(i_a - i_inj[0]) < TOL and abs(i_b - i_inj[1]) < TOL
    # lossless ideal part: the power drawn at a is the power entering the impedance
    assert abs(v_a * np.conj(i_a) - v_a / t * np.conj(_cx(dyn, "t.i"))) < TOL
    alg = _solve(*_wire({"t": transformer(R=R, X=X, tap=tap, shift=shift,
                                          form="algebraic")}, wiring))
    assert abs(_cx(alg, "t.i") - _cx(dyn, "t.i")) < TOL
    A = _jac(xs, eqs)
    _eig_match(np.linalg.eigvals(A), [-R * W / X + 1j * W, -R * W / X - 1j * W])


# --------------------------------------------------------------------------- load
@pytest.mark.parametrize("s,v_mag", [(1.25 + 0.5j, 1.0), (0.9 + 0.3j, 1.013), (1.0 + 0.35j, 0.9)])
def test_rl_load_draws_its_power_at_its_voltage(s, v_mag):
    R, X = load_impedance(s, v_mag)
    v = v_mag * np.exp(-0.07j)
    xs, eqs = _wire({"ld": rl_load(R=R, X=X)}, {("ld", "v"): v})
    i = _cx(_solve(xs, eqs), "ld.i")
    assert abs(v * np.conj(i) - s) < TOL
    A = _jac(xs, eqs)
    _eig_match(np.linalg.eigvals(A), [-R * W / X + 1j * W, -R * W / X - 1j * W])


# --------------------------------------------------------------------------- the contract
@pytest.mark.parametrize("make,kw,eps", [
    (rl_branch, dict(R=0.01, X=0.085), {"i": 0.085 / W}),
    (transformer, dict(X=0.06, tap=1.05, shift=0.2), {"i": 0.06 / W}),
    (rl_load, dict(R=0.7, X=0.28), {"i": 0.28 / W}),
    (shunt_capacitor, dict(B=0.3, G=0.1, injections=("a", "b")), {"v": 0.3 / W}),
    (pi_section, dict(R=0.01, X=0.085, B=0.176),
     {"v_a": 0.088 / W, "i": 0.085 / W, "v_b": 0.088 / W}),
])
def test_algebraic_residual_is_eps_times_the_dynamic_rate(make, kw, eps):
    """r_s = eps_s ds/dt identically: the same law in both forms, eps = X/w or B/w."""
    dyn, alg = make(**kw), make(form="algebraic", **kw)
    assert flow_variables(dyn) == flow_variables(alg) == tuple(dyn.state_labels)
    assert alg.nstates == 0
    f = dict(zip(dyn.state_labels, dyn.trace.f, strict=True))
    g = dict(zip(alg.output_labels, alg.trace.g, strict=True))
    rng = np.random.default_rng(3)
    syms = {s.name: s for s in list(alg.trace.u)}
    for _ in range(3):
        point = {s: rng.normal() for s in syms.values()}
        for n in flow_variables(dyn):
            stem = n[:-2]
            rate = float(f[n].xreplace(point))
            assert float(g[f"r_{n}"].xreplace(point)) == pytest.approx(eps[stem] * rate,
                                                                      rel=1e-12, abs=1e-12)


# --------------------------------------------------------------------------- a small network
def test_small_network_equilibrium_is_the_ybus_solution_and_its_modes_are_damped():
    """Stiff source - transformer (tap) - bus 2 - line (pi: half shunts on the buses) - bus 3
    with an RL load: the dynamic network's equilibrium equals Y_bus v = i (built by hand from
    the devices' admittances), and so does the algebraic network's solution."""
    R, X, B = 0.0119, 0.1008, 0.209
    tap, x_t = 1.02, 0.0586
    s_load = 0.9 + 0.3j
    r_l, x_l = load_impedance(s_load)
    v1 = 1.04 + 0j

    def net(form):
        blocks = {"t": transformer(R=0.0, X=x_t, tap=tap, form=form),
                  "n2": shunt_capacitor(B=B / 2, injections=("t", "line"), form=form),
                  "line": rl_branch(R=R, X=X, form=form),
                  "n3": shunt_capacitor(B=B / 2, injections=("line", "load"), form=form),
                  "ld": rl_load(R=r_l, X=x_l, form=form)}
        wiring = {("t", "v_a"): v1, ("t", "v_b"): [(1, "n2", "v")],
                  ("n2", "i_t"): [(1, "t", "i")], ("n2", "i_line"): [(-1, "line", "i")],
                  ("line", "v_a"): [(1, "n2", "v")], ("line", "v_b"): [(1, "n3", "v")],
                  ("n3", "i_line"): [(1, "line", "i")], ("n3", "i_load"): [(-1, "ld", "i")],
                  ("ld", "v"): [(1, "n3", "v")]}
        return _wire(blocks, wiring)

    xs, eqs = net("dynamic")
    dyn = _solve(xs, eqs)
    alg = _solve(*net("algebraic"))
    # hand-built Y_bus over buses (1, 2, 3), bus 1 a stiff source
    y_t, y_l, y_ld = 1 / (1j * x_t), 1 / complex(R, X), 1 / complex(r_l, x_l)
    Y = np.array([[y_t / tap**2, -y_t / tap, 0],
                  [-y_t / tap, y_t + y_l + 0.5j * B, -y_l],
                  [0, -y_l, y_l + 0.5j * B + y_ld]])
    v2, v3 = np.linalg.solve(Y[1:, 1:], -Y[1:, 0] * v1)
    assert abs(_cx(dyn, "n2.v") - v2) < TOL and abs(_cx(dyn, "n3.v") - v3) < TOL
    assert abs(_cx(dyn, "line.i") - y_l * (v2 - v3)) < TOL
    assert abs(_cx(dyn, "ld.i") - y_ld * v3) < TOL
    for k in dyn:
        assert abs(alg[k] - dyn[k]) < TOL
    J, _ = _linear(xs, eqs)
    lam = np.linalg.eigvals(J)
    # every mode damped by the line and load resistances (the transformer has R = 0);
    # the fastest is a line-charging resonance well above omega_o
    assert np.all(lam.real < 0)
    assert 2 * W < np.max(np.abs(lam.imag)) < 20 * W


# --------------------------------------------------------------------------- validation
def test_bad_parameters_and_options_are_refused_naming_them():
    with pytest.raises(ValueError, match=r"'X' = 0.0 must be > 0 in the dynamic form"):
        rl_branch(X=0.0)
    rl_branch(X=0.0, form="algebraic")                    # a short circuit is algebraic only
    with pytest.raises(ValueError, match=r"'B' = 0.0 must be > 0 in the dynamic form"):
        pi_section(B=0.0)
    with pytest.raises(ValueError, match=r"option 'form' = 'emt' is not one of"):
        rl_load(form="emt")
    with pytest.raises(ValueError, match=r"'tap' = -1.0 is outside the accepted range"):
        transformer(tap=-1.0)
    with pytest.raises(ValueError, match=r"option 'injections'"):
        shunt_capacitor(injections=("a", "a"))
    with pytest.raises(ValueError, match=r"'s' = .*accepted: P >= 0, Q >= 0"):
        load_impedance(1.0 - 0.2j)
    with pytest.raises(ValueError, match=r"'v_mag' = 0.0"):
        load_impedance(1.0 + 0.2j, 0.0)


# --------------------------------------------------------------------------- the 9-bus network
def _wscc9_network(form):
    """The WSCC 9-bus network of the case data from these devices, generator buses stiff at
    the published voltages (they have no capacitance: module docstring), loads series RL."""
    from etadesign.cases.wscc9 import WSCC9_PUBLISHED_VOLTAGES, wscc9

    case = wscc9()
    stiff = {g.bus for g in case.generators}
    v_fix = {b: m * np.exp(1j * np.radians(a)) for b, (m, a) in WSCC9_PUBLISHED_VOLTAGES.items()
             if b in stiff}
    blocks, wiring, inj, shunt = {}, {}, {}, {}

    def end(bus, blk, port, sign, stem="i"):
        if bus in stiff:
            wiring[(blk, port)] = v_fix[bus]
        else:
            wiring[(blk, port)] = [(1, f"n{bus}", "v")]
            inj.setdefault(bus, []).append((blk, sign, stem))

    for k, br in enumerate(case.branches):
        name = f"b{k}"
        if br.tap != 1.0 or br.phase_deg != 0.0 or br.b_half == 0.0:
            blocks[name] = transformer(R=br.r, X=br.x, tap=br.tap,
                                       shift=np.radians(br.phase_deg), form=form)
            end(br.from_bus, name, "v_a", -1, "i_a")
            end(br.to_bus, name, "v_b", -1, "i_b")
        else:
            blocks[name] = rl_branch(R=br.r, X=br.x, form=form)
            end(br.from_bus, name, "v_a", -1, "i_a")
            end(br.to_bus, name, "v_b", -1, "i_b")
        # a from-side half shunt behind the tap is seen at the bus as b_half/|t|^2
        for bus, b in ((br.from_bus, br.b_half / br.tap**2), (br.to_bus, br.b_half)):
            shunt[bus] = shunt.get(bus, 0.0) + b
    for k, ld in enumerate(case.loads):
        r, x = load_impedance(complex(ld.p, ld.q))
        blocks[f"ld{k}"] = rl_load(R=r, X=x, form=form)
        end(ld.bus, f"ld{k}", "v", -1)
    for bus, feeds in inj.items():
        names = tuple(f"{blk}_{stem}" for blk, _, stem in feeds)
        blocks[f"n{bus}"] = shunt_capacitor(B=shunt[bus], injections=names, form=form)
        for (blk, sign, stem), n in zip(feeds, names, strict=True):
            wiring[(f"n{bus}", f"i_{n}")] = [(sign, blk, stem)]
    return case, v_fix, _wire(blocks, wiring)


def test_wscc9_dynamic_network_equilibrium_is_the_ybus_solution_and_its_modes():
    """Equilibrium (dynamic) = solution (algebraic) = the project's Y_bus (with the loads'
    admittances) solved for buses 4-9; the modes quoted in the module docstring."""
    from etadesign.network.ybus import build_ybus

    case, v_fix, (xs, eqs) = _wscc9_network("dynamic")
    dyn = _solve(xs, eqs)
    alg = _solve(*_wscc9_network("algebraic")[2])
    ybus, index = build_ybus(case)
    Y = ybus.toarray()
    for ld in case.loads:
        Y[index[ld.bus], index[ld.bus]] += complex(ld.p, -ld.q)      # 1/Z = S*/|V|^2, |V| = 1
    fixed = sorted(v_fix)
    free = [b for b in sorted(index) if b not in v_fix]
    fi, ff = [index[b] for b in fixed], [index[b] for b in free]
    v = np.linalg.solve(Y[np.ix_(ff, ff)], -Y[np.ix_(ff, fi)] @ [v_fix[b] for b in fixed])
    for b, vb in zip(free, v, strict=True):
        assert abs(_cx(dyn, f"n{b}.v") - vb) < TOL
    for k in dyn:
        assert abs(alg[k] - dyn[k]) < TOL
    lam = np.linalg.eigvals(_jac(xs, eqs))
    res = lam[np.abs(lam.imag) > 2 * W]                 # the line-charging resonances
    dc = lam[np.abs(np.abs(lam.imag) - W) < 1e-6 * W]    # the dc-offset modes at +- j w
    assert np.max(np.abs(lam)) == pytest.approx(6.61e3, rel=1e-3)
    assert 5 * W < np.min(np.abs(res.imag)) and np.max(np.abs(res.imag)) < 17.6 * W
    assert -126 < np.min(res.real) and np.max(res.real) < -23
    assert dc.size == 12 and -952 < np.min(dc.real) and np.max(dc.real) < -24
