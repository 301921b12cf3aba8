"""The report's fidelity section (reports/fidelity.py) on a synthetic store, checked by hand."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest

from morlbench.reports import fidelity
from morlbench.reports.build import build_report
from morlbench.reports.tables import Interval

from test_report import PREFS2, two_objective, write_run


def test_verdict_boundaries():
    assert fidelity.verdict(Interval(0.5, 0.2, 0.8)) == "equivalent"
    assert fidelity.verdict(Interval(0.9, 0.5, 1.0)) == "equivalent", "an interval touching 0.5 contains it"
    assert fidelity.verdict(Interval(0.9, 0.51, 1.0)) == "ours better"
    assert fidelity.verdict(Interval(0.1, 0.0, 0.49)) == "reference better"
    assert fidelity.verdict(None) == "–"


@pytest.fixture(scope="module")
def fidelity_csv(tmp_path_factory):
    root = tmp_path_factory.mktemp("store")
    for s in range(4):
        # envelope clearly above its reference; capql equal to its; pcn below its reference
        write_run(root, "toy", "envelope", s, two_objective(4.0 + s, 4.0), PREFS2)
        write_run(root, "toy", "ref-envelope", s, two_objective(1.0, 1.0 + s), PREFS2)
        write_run(root, "toy", "capql", s, two_objective(2.0 + s, 2.0), PREFS2)
        write_run(root, "toy", "ref-capql", s, two_objective(2.0 + s, 2.0), PREFS2)
        write_run(root, "toy", "pcn", s, two_objective(0.5, 0.5), PREFS2)
        write_run(root, "toy", "ref-pcn", s, two_objective(3.0, 3.0), PREFS2)
    write_run(root, "toy", "random", 0, two_objective(1.0, 1.0), PREFS2)  # no reference: no row
    out = tmp_path_factory.mktemp("report")
    build_report(root, out, reps=2000, seed=0, plots=False)
    text = (out / "tables" / "fidelity.csv").read_text()
    assert "Fidelity" in (out / "README.md").read_text()
    return {r["ours"]: r for r in csv.DictReader(io.StringIO(text))}


def test_pairs_and_verdicts(fidelity_csv):
    assert set(fidelity_csv) == {"envelope", "capql", "pcn"}
    assert fidelity_csv["envelope"]["reference"] == "ref-envelope"
    assert fidelity_csv["envelope"]["verdict"] == "ours better"
    assert fidelity_csv["capql"]["verdict"] == "equivalent"
    assert fidelity_csv["pcn"]["verdict"] == "reference better"
    # every run of ours beats every reference run: POI 1 (0 for pcn), identical runs: ties count ½
    assert float(fidelity_csv["envelope"]["poi"]) == pytest.approx(1.0)
    assert float(fidelity_csv["pcn"]["poi"]) == pytest.approx(0.0)
    assert float(fidelity_csv["capql"]["poi"]) == pytest.approx(0.5)


def test_metric_and_throughput_cells(fidelity_csv):
    row = fidelity_csv["envelope"]
    # UT of two_objective(a, b) under λ ∈ {(1, 0), (0, 1)} is (a + b) / 2
    ut = [(4.0 + s + 4.0) / 2 for s in range(4)]
    assert float(row["ut_ours_mean"]) == pytest.approx(np.mean(ut))
    assert float(row["ut_ours_std"]) == pytest.approx(np.std(ut, ddof=1))
    assert row["ut_ours_n"] == "4"
    ref_ut = [(1.0 + 1.0 + s) / 2 for s in range(4)]
    assert float(row["ut_ref_mean"]) == pytest.approx(np.mean(ref_ut))
    # the fixture's runs take 1000 env steps in 2 + seed seconds of training
    assert float(row["steps_per_s_ours"]) == pytest.approx(np.mean([1000 / (2 + s) for s in range(4)]))
    assert float(row["steps_per_s_ref"]) == pytest.approx(float(row["steps_per_s_ours"]))
    for metric in ("hv", "eum"):
        assert row[f"{metric}_ours_mean"] and row[f"{metric}_ref_mean"]
