"""Topline sources of the normalised UT: named per env, and one aggregate never pools two sources."""

from __future__ import annotations

from morlbench import envs
from morlbench.reports import build, toplines


def test_shipped_data_name_their_topline_source():
    assert toplines.source_of(envs.normalisation(envs.resolve("dst"))) == toplines.KNOWN_FRONT
    assert toplines.source_of(envs.normalisation(envs.resolve("hopper3d"))) in (
        toplines.PAPER_CONSTANT, toplines.SAC_EXPERTS)
    assert toplines.source_of({"topline": "sac-experts", "high_source": "constant: paper"}) == toplines.SAC_EXPERTS
    assert toplines.source_of({"high_source": "something else"}) == toplines.UNSTATED


def test_mixed_sources_refuse_the_aggregate_with_a_message():
    same = {"a": toplines.SAC_EXPERTS, "b": toplines.SAC_EXPERTS}
    assert toplines.mixed_message(same) is None
    msg = toplines.mixed_message({"dst": toplines.KNOWN_FRONT, "hopper3d": toplines.SAC_EXPERTS})
    assert msg and "dst: known-front; hopper3d: sac-experts" in msg and "--allow-mixed" in msg
    agg = build._Aggregate([], [], {}, {}, [], refused=msg)
    assert build._aggregate_status(agg) == msg
