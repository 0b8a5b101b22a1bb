r"""The identities behind eta-control, proven with sympy and checked numerically.

Every identity function returns one :class:`~etadesign.symbolic.checks.Check`.
Complex quantities are written as ``x_d + j x_q`` in real symbols; functions
of time are sympy functions of ``t``, differentiated exactly and then turned
into jets for the simplification and the random evaluation
(:mod:`etadesign.symbolic.cf_forms`).  The statements, each group in its module
(:mod:`~etadesign.symbolic.cf_identities`: 1, 2, 8;
:mod:`~etadesign.symbolic.eta_identities`: 4, 5;
:mod:`~etadesign.symbolic.limiter_identities`: 6;
:mod:`~etadesign.symbolic.regfm_identities`: 7), are gathered here in
:data:`IDENTITIES`, and every name is importable from here.

The statements (per unit, eta in rad/s, rho in 1/s):

1. complex frequency: :math:`\dot{\bar u} = \bar\eta\,\bar u`,
   :math:`\bar\eta = \tfrac{d}{dt}\ln|\bar u| + \jmath\dot\alpha`;
2. Park derivative: :math:`\bar\eta\bar v = (\tfrac{d}{dt} + \jmath\omega_{dq})\bar v`,
   :math:`\rho = (v_d\dot v_d + v_q\dot v_q)/|v|^2`,
   :math:`\omega - \omega_{dq} = (v_d\dot v_q - v_q\dot v_d)/|v|^2`;
4. branch current dynamics, single branch and several branches with a shunt;
5. eta-control: reduced known-admittance law, estimated = known, the
   regularised estimate and its limits, zero law at steady state, tracking
   implies :math:`\bar\eta_h = \bar\eta^{ref}`;
6. circle limiter and its back-calculation (on the block's traced equations);
7. REGFM_A1 P-f loop as a swing equation, droop limit (traced equation);
8. the index mu as the arc length of :math:`\ln\bar v_r`.

(Item 3, the printed forms, is :mod:`etadesign.symbolic.errata`; item 9, small
signal, is :mod:`etadesign.symbolic.smallsignal`.)
"""

from __future__ import annotations

from etadesign.symbolic.cf_forms import OMEGA_O, cf_from_definition, park_cf, t
from etadesign.symbolic.cf_identities import (
    complex_frequency,
    mu_arc_length,
    mu_arc_length_trajectory,
    park_components,
    park_derivative,
)
from etadesign.symbolic.eta_identities import (
    branch_current,
    branch_current_multi,
    eta_estimate_regularised,
    eta_estimated_equals_known,
    eta_known_reduces,
    eta_steady_state,
    eta_tracking,
    law_estimated,
    law_known,
)
from etadesign.symbolic.limiter_identities import (
    backcalc_eta_keeps_angle,
    backcalc_reference_turns,
    limiter_magnitude_angle,
)
from etadesign.symbolic.regfm_identities import regfm_droop_limit, regfm_swing

__all__ = [
    "OMEGA_O", "t", "park_cf", "cf_from_definition", "law_known", "law_estimated",
    "complex_frequency", "park_derivative", "park_components",
    "branch_current", "branch_current_multi",
    "eta_known_reduces", "eta_estimated_equals_known", "eta_estimate_regularised",
    "eta_steady_state", "eta_tracking",
    "limiter_magnitude_angle", "backcalc_eta_keeps_angle", "backcalc_reference_turns",
    "regfm_swing", "regfm_droop_limit", "mu_arc_length", "mu_arc_length_trajectory",
    "IDENTITIES",
]

#: The identity functions of this module, in the order of the statements.
IDENTITIES = (
    complex_frequency, park_derivative, park_components, branch_current, branch_current_multi,
    eta_known_reduces, eta_estimated_equals_known, eta_estimate_regularised, eta_steady_state,
    eta_tracking, limiter_magnitude_angle, backcalc_eta_keeps_angle, backcalc_reference_turns,
    regfm_swing, regfm_droop_limit, mu_arc_length, mu_arc_length_trajectory,
)
