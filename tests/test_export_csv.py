"""The result table's CSV: the csv module's dialect, 10 significant digits, every float."""

from __future__ import annotations

import csv

import numpy as np

from etadesign.export import write_columns_csv


def test_the_table_is_the_csv_modules_rendering_of_10_digit_values(tmp_path):
    rng = np.random.default_rng(1)
    cols = {"t": np.linspace(0.0, 1.0, 40), "V_1": rng.normal(size=40) * 1e5,
            "mu": np.r_[np.nan, np.inf, -np.inf, -0.0, 1e-300, 5e-324, rng.normal(size=34)]}
    path = write_columns_csv(cols, tmp_path / "sub" / "result.csv")
    ref = tmp_path / "ref.csv"
    with open(ref, "w", newline="") as fh:         # the reference: one writer call per row
        w = csv.writer(fh)
        w.writerow(list(cols))
        for row in np.column_stack(list(cols.values())):
            w.writerow([f"{v:.10g}" for v in row])
    assert path.read_bytes() == ref.read_bytes()
    back = np.loadtxt(path, delimiter=",", skiprows=1)
    np.testing.assert_allclose(back[:, 1], cols["V_1"], rtol=5e-10, atol=0)
