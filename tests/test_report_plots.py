"""Report figures as a paper reader sees them, checked on the Figure objects (nothing is rendered to disk).

Each test builds one figure from tiny hand-made inputs and asserts what a reader relies on: every algorithm
in the legend, coinciding front points still visible, interval axes padded beyond every estimate, a title,
axis factors chosen from the data, readable POI text on dark cells, a labelled colour bar, and the
single-run mark.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
from matplotlib.colors import to_rgba

from morlbench.reports import plots
from morlbench.reports.tables import SINGLE_RUN

LABELS = [f"algo-{k:02d}" for k in range(12)]


def _legend_texts(fig) -> list[str]:
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def test_styles_give_twelve_algorithms_distinct_looks():
    st = plots.styles(LABELS)
    looks = {(s.colour, s.marker, s.linestyle) for s in st.values()}
    assert len(looks) == 12
    # Neighbours in the label order never share a colour (tab20's pairs are split apart).
    colours = [st[lb].colour for lb in LABELS]
    assert all(a != b for a, b in itertools.pairwise(colours))


def test_front_plot_keeps_every_algorithm_visible_where_fronts_coincide():
    front = np.array([[0.0, 10.0], [5.0, 5.0], [10.0, 0.0]])
    points = {lb: front.copy() for lb in LABELS}  # every algorithm found the same three points
    fig = plots.front_figure("dst", ("treasure", "time"), points, points, plots.styles(LABELS), known_front=front)
    assert _legend_texts(fig) == [*LABELS, "known front"]
    ax = fig.axes[0]
    markers = [c for c in ax.collections if len(c.get_offsets()) == 3 and c.get_sizes().size == 1]
    sizes = [float(c.get_sizes()[0]) for c in markers[: len(LABELS)]]
    # Drawn in label order, each smaller than the one below it: concentric markers, none hidden.
    assert sizes == sorted(sizes, reverse=True) and sizes[-1] > 10
    zorders = [c.get_zorder() for c in markers[: len(LABELS)]]
    assert zorders == sorted(zorders)
    # Edges are a darker shade of the face, not black for everyone.
    first = markers[0]
    face, edge = first.get_facecolor()[0], first.get_edgecolor()[0]
    assert np.allclose(edge[:3], 0.6 * face[:3]) and not np.allclose(edge[:3], 0.0)
    assert "dst: final evaluation" in fig._suptitle.get_text()


def test_front_markers_keep_one_size_where_fronts_do_not_meet():
    points = {"a": np.array([[0.0, 2.0], [2.0, 0.0]]), "b": np.array([[1.0, 1.5], [1.5, 1.0]])}
    fig = plots.front_figure("e", ("x", "y"), points, points, plots.styles(["a", "b"]))
    sizes = {float(c.get_sizes()[0]) for c in fig.axes[0].collections[1:]}
    assert sizes == {36.0}  # 6-point markers for everyone
    assert "first algorithm largest" not in fig._suptitle.get_text()


def test_front_plot_thins_large_clouds_and_says_so():
    rng = np.random.default_rng(0)
    cloud = rng.uniform(size=(600, 2))
    fig = plots.front_figure("e", ("a", "b"), {"x": cloud}, {"x": cloud[:2]}, plots.styles(["x"]), max_cloud=100)
    faint = fig.axes[0].collections[0]
    assert len(faint.get_offsets()) == 100
    assert "returns (at most 100 per algorithm)" in " ".join(fig._suptitle.get_text().split())


def test_interval_axes_are_padded_and_titled():
    estimates = {
        "iqm": {"a": (0.0, 0.0, 0.0), "b": (50.0, 40.0, 90.0)},
        "mean": {"a": (5.0, 5.0, 5.0), "b": (60.0, 55.0, 65.0)},
    }
    fig = plots.interval_figure(estimates, plots.styles(["a", "b"]), flagged={"a"}, title="My title")
    assert fig._suptitle.get_text() == "My title"
    for ax, metric in zip(fig.axes, estimates, strict=True):
        lo, hi = ax.get_xlim()
        values = [v for iv in estimates[metric].values() for v in iv]
        assert lo < min(values) and hi > max(values)  # no estimate on the frame
        assert min(values) - lo >= 0.05 * (max(values) - min(values))
    ticks = [t.get_text() for t in fig.axes[0].get_yticklabels()]
    assert ticks == [f"a {SINGLE_RUN}", "b"]
    assert SINGLE_RUN in fig._supxlabel.get_text()


def test_poi_text_is_white_on_dark_cells_and_the_colour_bar_is_labelled():
    poi = {("a", "b"): (0.98, 0.9, 1.0), ("b", "a"): (0.02, 0.0, 0.1), ("a", "c"): (0.5, 0.4, 0.6),
           ("c", "a"): (0.5, 0.4, 0.6), ("b", "c"): (0.3, 0.2, 0.4), ("c", "b"): (0.7, 0.6, 0.8)}
    fig = plots.poi_figure(poi, ["a", "b", "c"])
    ax = fig.axes[0]
    colour = {t.get_text().split("\n")[0]: to_rgba(t.get_color()) for t in ax.texts}
    assert colour["0.98"] == to_rgba("white") and colour["0.02"] == to_rgba("white")  # deep blue / deep red
    assert colour["0.50"] == to_rgba("black")  # the pale middle of the map
    assert fig.axes[1].get_ylabel() == "P(X > Y)"


def test_curve_axes_choose_their_factor_from_the_data():
    rows = [("x", s, step, 0.004 + 0.001 * s, 2.0e7) for s in range(2) for step in (0, 50_000, 100_000)]
    frame = pd.DataFrame(rows, columns=["label", "seed", "step", "ut", "hv"])
    fig = plots.curves_figure("walker2d", frame, plots.styles(["x"]), {"ut": 3, "hv": 7})
    ut_ax, hv_ax = fig.axes[:2]
    assert ut_ax.get_ylabel() == "UT (×10⁻³)"  # not the paper's ×10³ over ticks of 0.000004
    assert hv_ax.get_ylabel() == "HV (×10⁷)"  # the paper's factor fits these data
    assert plots.steps_text(50_000) == "50k" and plots.steps_text(1_500_000) == "1.5M"
    assert _legend_texts(fig) == ["x"]
