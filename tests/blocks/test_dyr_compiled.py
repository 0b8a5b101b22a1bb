"""GENROU + IEEEX1 + IEEEG1 compile into the fused engine and evaluate as their blocks do."""

import warnings

import control as ct
import numpy as np

from blocks.exciters import ieeex1_exciter
from blocks.genrou import genrou_machine
from blocks.governors import ieeeg1
from etadesign.fast import compile_system


def test_fused_form_of_machine_exciter_governor_equals_the_blocks():
    g = genrou_machine(name="m", S_10=0.05, S_12=0.3, R_s=0.002)
    e = ieeex1_exciter(name="e", E_1=2.8, S_E1=0.04, E_2=3.73, S_E2=0.33, K_E=-0.05)
    gv = ieeeg1(name="g")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)        # unused block outputs
        sys = ct.interconnect(
            [g, e, gv], connections=[["m.E_fd", "e.E_fd"], ["m.T_M", "g.P_m"],
                                     ["e.v_t", "m.v_t"], ["g.omega", "m.omega"]],
            inplist=["m.v_d", "m.v_q", "g.P_ref"], outlist=["m.i_d", "m.i_q", "m.T_E"],
            inputs=["vd", "vq", "pref"], outputs=["id", "iq", "te"])
    fs = compile_system(sys, backend="numpy", cache=False)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.uniform(0.2, 1.2, sys.nstates)
        x[sys.state_labels.index("g_GV")] = 0.5                  # inside the valve limits
        u = np.array([rng.uniform(0.5, 1.0), rng.uniform(-0.5, 0.5), 0.5])
        ref = sys._rhs(0.0, x, u)
        assert np.allclose(fs.rhs(x, u), ref, rtol=1e-12, atol=1e-12)
        assert np.allclose(fs.out(x, u), sys._out(0.0, x, u), rtol=1e-12, atol=1e-12)
        # the analytic Jacobian against central differences
        h = 1e-6
        fd = np.column_stack([(sys._rhs(0.0, x + h * c, u) - sys._rhs(0.0, x - h * c, u))
                              / (2 * h) for c in np.eye(sys.nstates)])
        assert np.allclose(fs.jac_x(x, u), fd, rtol=1e-6, atol=1e-6)
