"""The noisy-load study's rendering (:mod:`etadesign.report.noise`) on a made-up result:
the verdict's numbers come from the rows, the table has one row per control and speed with
every cell, a failed point shows its status and no numbers."""

from __future__ import annotations

import pytest

from etadesign.report.noise import (
    NOISE_FIGURE,
    noise_section,
    noise_table,
    noise_verdict,
    plot_noise_envelopes,
    write_noise_report,
)


def _row(control: str, speed: float, v2_std: float, f2_std: float, *, ok: bool = True,
         eta: bool = False) -> dict:
    if not ok:
        return {"control": control, "noise_speed": speed, "n_seeds": 0, "n_errors": 2,
                "status": "2 of 2 runs failed: network collapse"}
    r = {"control": control, "noise_speed": speed, "n_seeds": 2, "n_errors": 0,
         "status": "normal", "v2_mean": 1.025, "v2_std": v2_std,
         "v2_env_low": 1.025 - 3 * v2_std, "v2_env_high": 1.025 + 3 * v2_std,
         "f2_mean_hz": 60.0, "f2_std_hz": f2_std, "f2_env_low_hz": 60 - 3 * f2_std,
         "f2_env_high_hz": 60 + 3 * f2_std, "f2_pll_std_hz": f2_std / 2,
         "omega_h_err_rms": 0.5, "rho_h_err_rms": 0.2, "mu": 100.0 * (1 + speed),
         "mu_meas": 50.0, "rho_k_err_rms": None, "omega_k_err_rms": None}
    if eta:
        r.update(rho_k_err_rms=0.3, omega_k_err_rms=0.7)
    return r


def _study(fail: bool = False) -> dict:
    rows = [_row("standard_pll", 0.0, 0.0, 0.0), _row("standard_pll", 5.0, 1e-3, 0.05),
            _row("standard_pll", 20.0, 2e-3, 0.04),
            _row("eta_pll", 0.0, 0.0, 0.0, eta=True),
            _row("eta_pll", 5.0, 0.5e-3, 0.06, eta=True),
            _row("eta_pll", 20.0, 0.5e-3, 0.02, eta=True, ok=not fail)]
    return {"controls": ["standard_pll", "eta_pll"], "speeds": [0.0, 5.0, 20.0],
            "seeds": [0, 1], "rows": rows, "kalman_available": False,
            "settings": {"sigma_rel": 0.05, "load_bus": 5, "t_final_s": 100.0, "dt_s": 1e-3,
                         "em_settings": {"theta": 0.5}}}


def test_the_verdict_is_computed_from_the_rows():
    v = noise_verdict(_study())
    assert any("no width" in s for s in v)
    # eta / Standard: |v2| 0.5e-3/1e-3 = 0.50 and 0.5e-3/2e-3 = 0.25; f2 1.20 and 0.50
    assert "σ of |v₂| is 0.25–0.50 × Standard's (speeds 5–20 1/s); lower at every noise " \
           "speed." in " ".join(v)
    assert "σ of f₂ is 0.50–1.20 × Standard's (speeds 5–20 1/s); lower at 20 1/s only." \
        in " ".join(v)
    assert any("0.3 1/s rms in ρ and 0.7 rad/s in ω" in s for s in v)
    assert any("Kalman" in s for s in v)


def test_a_failed_point_is_named_and_shows_no_numbers():
    st = _study(fail=True)
    v = noise_verdict(st)
    assert v[0].startswith("1 of 6 points have failed runs: η (PLLs) at 20 1/s")
    header, rows = noise_table(st)
    assert all(len(r) == len(header) for r in rows) and len(rows) == 6
    bad = rows[-1]
    assert bad[-1].startswith("2 of 2 runs failed") and set(bad[3:-1]) == {"—"}


def test_section_and_files(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    md = noise_section(_study())
    assert md.count("| Standard (PLL) |") == 3 and md.count("| η (PLLs) |") == 3
    assert f"![noise envelopes]({NOISE_FIGURE})" in md and "θ = 0.5" in md
    fig = plot_noise_envelopes(_study())
    assert len(fig.axes) == 4
    plt.close(fig)
    assert write_noise_report(_study(), tmp_path) == ["noise.md", NOISE_FIGURE]
    assert (tmp_path / NOISE_FIGURE).stat().st_size > 10_000
    assert (tmp_path / "noise.md").read_text() == md


def _unstable_study() -> dict:
    """_study() with the eta loop linearly unstable (as the 9-bus eta_pll loop is) and its
    crossings."""
    st = _study()
    note = "linearly unstable at t = 0 (rightmost eigenvalue 0.06966+4.812j 1/s)"
    for r in st["rows"]:
        eta = r["control"] == "eta_pll"
        r.update(rightmost_eigenvalue=[0.06966, 4.812] if eta else [-0.0287, 0.0],
                 linearly_unstable=eta, stability="linearly unstable" if eta else "stable",
                 stability_text=note if eta else "linearly stable")
        if eta:
            r.update(status="linearly unstable", status_note=note)
    st["stability"] = {"eta_pll": {"rightmost_eigenvalue": [0.06966, 4.812],
                                   "linearly_unstable": True},
                       "standard_pll": {"rightmost_eigenvalue": [-0.0287, 0.0],
                                        "linearly_unstable": False}}
    st["boundaries"] = [
        {"control": "eta_pll", "parameter": "omega_pll_gain", "value": 4.1662,
         "bracket": [1.0, 8.0], "stable_side": "above", "tol": 1e-4,
         "params": {"est_k.Kp_w": 0.20831, "est_k.Ki_w": 0.41662},
         "root_at": [5e-7, 4.7883]},
        {"control": "eta_pll", "parameter": "K_eta", "value": 0.05505,
         "bracket": [0.05, 1.0], "stable_side": "below", "tol": 1e-4, "params": {},
         "root_at": [-2e-7, 2.5524]}]
    return st


def test_an_unstable_loop_prints_its_status_and_root_not_its_statistics(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    st = _unstable_study()
    header, rows = noise_table(st)
    i_root, i_num = header.index("rightmost eigenvalue at t = 0"), slice(3, 14)
    eta = [r for r in rows if r[0] == "η (PLLs)"]
    std = [r for r in rows if r[0] == "Standard (PLL)"]
    assert len(eta) == 3 and len(std) == 3
    for r in eta:
        assert set(r[i_num]) == {"unstable"}, r          # no pooled number at all
        assert r[i_root] == "+0.0697 ± 4.812j 1/s"
        assert r[-1].startswith("linearly unstable at t = 0") and "0.06966+4.812j" in r[-1]
    assert std[1][4] == "1.00e-03" and std[1][-1] == "normal"     # the stable loop: numbers
    v = " ".join(noise_verdict(st))
    assert "η (PLLs) is linearly unstable at its equilibrium (rightmost eigenvalue " \
           "+0.0697 ± 4.812j 1/s, growing as e^(0.0697 t): × 1.06e+03 over 100 s)" in v
    assert "× Standard's" not in v and "failed runs" not in v
    assert "stable with ω-PLL gains ≥ 4.166 × the method's in both estimators (K_P ≥ " \
           "0.2083, K_I ≥ 0.4166 pu" in v
    assert "η (PLLs) is stable with K_eta ≤ 0.05505, within [0.05, 1]" in v
    md = noise_section(st)
    assert "5.00e-04" not in md and "| unstable |" in md       # eta's sigma|v2| withheld
    fig = plot_noise_envelopes(st)
    labels = [t.get_text() for ax in fig.axes[:2] for t in ax.get_legend().get_texts()]
    assert any("LINEARLY UNSTABLE (+0.0697 ± 4.812j 1/s)" in t for t in labels)
    assert len(fig.axes[0].collections) == 1          # a band for Standard only
    plt.close(fig)
