"""The worked case (slow): the 9-bus eta loop tuned for zeta >= 5 % with a 50 ms delay
(aligned placement), against the method's hand-picked K_eta = 0.2.

Checked, each from a fresh loop: the tuned loop meets every requirement and settles in the
time domain (nonlinear load step; the linear retarded loop decays), while K_eta = 0.2 (with
T_wo = 50 s) leaves the 0.76 Hz mode at about 1 % damping and tolerates about 10 ms, so
that its delayed loop grows.
"""

from __future__ import annotations

import pytest

from etadesign.design.worked_case import worked_case


@pytest.mark.slow
def test_the_tuned_9_bus_loop_meets_what_the_hand_picked_gain_does_not():
    rec = worked_case(("aligned",), starts=1)
    r = rec["placements"]["aligned"]
    tuned, ref = r["tuned"], r["reference"]
    assert tuned["verified"]
    assert all(q["met"] for q in tuned["requirements"].values())
    assert tuned["requirements"]["delay_margin"]["achieved"] >= 0.05
    assert tuned["requirements"]["zeta_min"]["achieved"] >= 0.05 - 1e-6
    td = tuned["verification"]["time_domain"]
    assert td["load_step"]["ok"] and td["dde_growth_rate_per_s"] < 0
    assert not ref["verified"]
    assert ref["requirements"]["zeta_min"]["achieved"] < 0.02
    assert ref["requirements"]["delay_margin"]["achieved"] < 0.05
    assert ref["time_domain"]["dde_growth_rate_per_s"] > 0
