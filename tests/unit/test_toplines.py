"""Topline sources of the normalised UT: named per env, and one aggregate never pools two sources."""

from __future__ import annotations

from morlbench import envs
from morlbench.reports import build, toplines


def test_shipped_data_name_their_topline_source():
    assert toplines.source_of(envs.normalisation(envs.resolve("dst"))) == toplines.KNOWN_FRONT
    hopper = envs.normalisation(envs.resolve("hopper3d"))
    assert toplines.source_of(hopper) == hopper.get("topline", toplines.PAPER_CONSTANT)
    # The paper-constant note mentions that there are "no SAC experts yet": never read as experts.
    note = {"high_source": "constant: MORL-FB UT reported in the paper (tab:continuous); no SAC experts yet"}
    assert toplines.source_of(note) == toplines.PAPER_CONSTANT
    assert toplines.source_of({"topline": "sac-experts", "high_source": "constant: paper"}) == toplines.SAC_EXPERTS
    assert toplines.source_of({"high_source": "something else"}) == toplines.UNSTATED


def test_mixed_sources_refuse_the_aggregate_with_a_message():
    same = {"a": toplines.SAC_EXPERTS, "b": toplines.SAC_EXPERTS}
    assert toplines.mixed_message(same) is None
    msg = toplines.mixed_message({"dst": toplines.KNOWN_FRONT, "hopper3d": toplines.SAC_EXPERTS})
    assert msg and "dst: known-front; hopper3d: sac-experts" in msg and "--allow-mixed" in msg
    agg = build._Aggregate([], [], {}, {}, [], refused=msg)
    assert build._aggregate_status(agg) == msg


def _store(allow_mixed: bool, second: str):
    from types import SimpleNamespace as NS

    def env(name, source):
        return NS(name=name, labels=["morl-fb"], normalisation={"topline": source, "low": [0.0], "high": [1.0]})

    store = NS(envs={"a": env("a", toplines.SAC_EXPERTS), "b": env("b", second)}, allow_mixed=allow_mixed)
    run_m = NS(values={("a", "morl-fb", "nu"): {0: 50.0}, ("b", "morl-fb", "nu"): {0: 70.0}})
    return store, run_m


def test_the_report_aggregate_pools_one_topline_source_only():
    agg = build._score_dict(*_store(False, toplines.KNOWN_FRONT))
    assert agg.tasks == [] and agg.labels == [] and "a: sac-experts; b: known-front" in agg.refused
    assert any("Topline source: known-front" in n for n in agg.notes)
    allowed = build._score_dict(*_store(True, toplines.KNOWN_FRONT))
    assert allowed.tasks == ["a", "b"] and allowed.labels == ["morl-fb"] and not allowed.refused
    assert any("--allow-mixed" in n for n in allowed.notes)
    same = build._score_dict(*_store(False, toplines.SAC_EXPERTS))
    assert same.tasks == ["a", "b"] and not same.refused
