"""The ``z-tsne`` experiment: recorded training z (``record_z``, ``Algorithm.artifacts()`` -> ``RUN/artifacts``),
tracked preferences (``track_prefs`` -> phase ``track`` rows) and the report's ``zdist`` sections.

Recording must never change training (bit-identical parameters with it on and off), the artifact must be
the same after a stop and resume, the track rows must be exactly the rollouts the harness promises (a fresh
``begin_evaluation`` seed and its own reset seeds per block) and invisible to every other report table.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch

from _runs import invoke, request
from morlbench import registry, results, runner, sweep
from morlbench.core import zrecord
from morlbench.core.seeding import SeedBundle
from morlbench.runner.plan import TRACK_DRAWS
from test_report import PREFS2, two_objective, write_run
from unit.test_morl_fb import STEPS, build

TRACK = ((0.7, 0.3),)


# ---------------------------------------------------------------------------- the reservoir


class _Draws:
    """A stand-in generator: ``integers`` returns the given slots (checked against their bounds)."""

    def __init__(self, slots):
        self.slots = list(slots)

    def integers(self, low, high):
        high = np.atleast_1d(high)
        out = np.asarray(self.slots[: len(high)], dtype=np.int64)
        del self.slots[: len(high)]
        assert np.all(out >= low) and np.all(out < high)
        return out


def test_reservoir_fills_then_replaces_the_drawn_slot_with_the_last_row_winning():
    res = zrecord.ZReservoir(3, 2, _Draws([1, 4, 1, 0]))
    res.add(np.arange(4.0).reshape(2, 2), step=7, kind=zrecord.ROLLOUT)  # rows 0, 1 -> slots 0, 1
    assert len(res) == 2 and res.seen == 2
    # rows t = 2..6: t=2 fills slot 2; t=3..6 draw slots 1, 4 (kept out), 1, 0: slot 1 ends with t = 5
    rows = np.arange(10.0, 20.0).reshape(5, 2)
    res.add(torch.as_tensor(rows), step=9, kind=zrecord.UPDATE)
    a = res.arrays()
    np.testing.assert_array_equal(a["z"], [rows[4], rows[3], rows[0]])
    np.testing.assert_array_equal(a["step"], [9, 9, 9])
    np.testing.assert_array_equal(a["kind"], [zrecord.UPDATE] * 3)
    assert int(a["seen"]) == 7 and int(a["capacity"]) == 3


def test_reservoir_sample_is_uniform_over_everything_offered():
    hits = np.zeros(60)
    reps = 600
    for rep in range(reps):
        res = zrecord.ZReservoir(6, 1, np.random.default_rng(rep))
        for start in range(0, 60, 7):  # batches of 7, like rows of several updates
            res.add(np.arange(start, min(start + 7, 60), dtype=np.float32)[:, None], step=start, kind=2)
        hits[res.arrays()["z"][:, 0].astype(int)] += 1
    freq = hits / reps  # each row should be kept with probability 6 / 60
    assert abs(freq.mean() - 0.1) < 1e-9
    assert np.all(np.abs(freq - 0.1) < 0.05), freq.round(3)
    assert abs(freq[:30].mean() - freq[30:].mean()) < 0.02  # early and late rows alike


def test_reservoir_state_round_trips_and_off_records_nothing():
    res = zrecord.ZReservoir(4, 3, np.random.default_rng(1))
    res.add(np.ones((9, 3)), 1, 2)
    twin = zrecord.ZReservoir(4, 3, np.random.default_rng(99))
    twin.load_state_dict(res.state_dict())
    for r in (res, twin):
        r.add(np.arange(15.0).reshape(5, 3), 2, 1)
    for key, value in res.arrays().items():
        np.testing.assert_array_equal(value, twin.arrays()[key])
    off = zrecord.ZReservoir(0, 3, np.random.default_rng(0))
    off.add(np.ones((5, 3)), 0, 1)
    assert not off.on and len(off) == 0 and off.seen == 0
    with pytest.raises(ValueError, match="record_z"):
        zrecord.ZReservoir(-1, 3, np.random.default_rng(0))


# ---------------------------------------------------------------------------- recording in the algorithms


def _tree_equal(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_tree_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_tree_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, torch.Tensor):
        return torch.equal(a, b)
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize(("algo", "env", "overrides"), [
    ("morl-fb", "walker2d", {}), ("morl-fb", "walker2d", {"z_sampling": "gaussian"}), ("morl-fb", "dst", {}),
    ("fb", "walker2d", {}),
])
def test_recording_z_leaves_training_bit_identical(handle_factory, algo, env, overrides):
    plain, _ = build(handle_factory, algo, env, overrides)
    rec, _ = build(handle_factory, algo, env, {**overrides, "record_z": 10**6})  # keeps everything
    small, _ = build(handle_factory, algo, env, {**overrides, "record_z": 5})  # full at once: draws slots
    for a in (plain, rec, small):
        list(a.train(STEPS))
    sa = plain.state_dict()
    assert "z_record" not in sa
    for other in (rec, small):
        sb = other.state_dict()
        sb.pop("z_record")
        assert _tree_equal(sa, sb)
    assert small._zrec.seen > 5 and len(small._zrec) == 5
    # Everything offered is kept (capacity above the count): one z per episode start (+ FB's 300-step
    # resamples) and per gradient step (morl-fb continuous: one per batch; discrete and fb: one per row).
    kind = rec._zrec.arrays()["kind"]
    rows_per_update = 1 if (algo == "morl-fb" and env != "dst") else rec.cfg.batch_size
    assert (kind == zrecord.UPDATE).sum() == rec.updates * rows_per_update > 0
    started = rec.episodes + (rec.obs is not None)
    rollouts = (kind != zrecord.UPDATE).sum()
    assert rollouts == started if algo == "morl-fb" else rollouts >= started
    steps = rec._zrec.arrays()["step"]
    assert np.all(steps[kind == zrecord.WARMUP] < rec.cfg.start_steps)
    assert np.all(steps[kind == zrecord.ROLLOUT] >= rec.cfg.start_steps)
    if overrides.get("z_sampling") == "gaussian":
        z = rec._zrec.arrays()["z"]
        np.testing.assert_allclose(np.linalg.norm(z, axis=1), np.sqrt(rec.cfg.z_dim), rtol=1e-5)


def test_artifacts_hold_the_reservoir_and_probe_z_equal_to_test_time_inference(handle_factory):
    a, _ = build(handle_factory, "morl-fb", "walker2d", {"record_z": 40})
    assert build(handle_factory, "morl-fb", "walker2d")[0].artifacts() == {}
    list(a.train(STEPS))
    before = a.state_dict()
    art = a.artifacts()["z"]
    assert _tree_equal(before, a.state_dict())  # artifacts() reads, never advances anything
    assert art["z"].shape == (40, a.cfg.z_dim) and int(art["seen"]) > 40 and int(art["probe_step"]) == STEPS
    np.testing.assert_array_equal(art["probe_prefs"], zrecord.probe_prefs(2))
    k = 3
    expect = a._eval_z(SeedBundle(0).numpy("z-record-probe", k), art["probe_prefs"][k])
    np.testing.assert_allclose(art["probe_z"][k], expect.numpy(), rtol=1e-6)
    assert len(zrecord.probe_prefs(3)) == 15 and len(zrecord.probe_prefs(5)) == 6


# ---------------------------------------------------------------------------- the harness


def _hopper_request(root: Path, **kw):
    tiny = {"start_steps": 60, "batch_size": 16, "hidden_dim": 16, "feature_dim": 8, "z_dim": 4,
            "inference_size": 32, "update_every": 2, "log_every": 50, "record_z": 30}
    opts = {"budget": 240, "preset": "smoke", "eval_protocol": "smoke", "eval_prefs": 2, "eval_episodes": 1,
            "curve_prefs": 1, "eval_every": 0, "checkpoint_every": 80, **kw}
    return request(root, algo="morl-fb", env="hopper3d", overrides=tiny, **opts)


def _npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


def test_the_artifact_is_written_atomically_and_a_resumed_run_writes_the_same(tmp_path, monkeypatch):
    ref = runner.run_one(_hopper_request(tmp_path / "ref"))
    assert ref.status == "complete", ref
    art = ref.run_dir / "artifacts" / "z.npz"
    assert art.is_file() and not list(art.parent.glob(".*.tmp"))
    whole = _npz(art)
    assert whole["z"].shape == (30, 4) and int(whole["probe_step"]) == 240
    monkeypatch.setenv("MORLBENCH_FAULT", "raise@170")
    assert runner.run_one(_hopper_request(tmp_path / "cut")).status == "failed"
    monkeypatch.delenv("MORLBENCH_FAULT")
    cut = next((tmp_path / "cut").rglob("seed-0"))
    mid = _npz(cut / "artifacts" / "z.npz")  # written with the checkpoint at 160
    assert int(mid["probe_step"]) == 160 and int(mid["seen"]) < int(whole["seen"])
    out = runner.run_one(_hopper_request(tmp_path / "cut"))
    assert out.status == "complete" and results.read_manifest(out.run_dir)["resumes"] == [160]
    resumed = _npz(out.run_dir / "artifacts" / "z.npz")
    assert resumed.keys() == whole.keys()
    for key in whole:
        np.testing.assert_array_equal(resumed[key], whole[key], err_msg=key)


def test_record_z_at_zero_keeps_the_config_hash_and_other_values_change_it(tmp_path):
    base = runner.plan(request(tmp_path, algo="morl-fb", budget=400))
    assert runner.plan(request(tmp_path, algo="morl-fb", budget=400, overrides={"record_z": 0})).config_hash \
        == base.config_hash
    assert runner.plan(request(tmp_path, algo="morl-fb", budget=400, overrides={"record_z": 5})).config_hash \
        != base.config_hash
    # a plan without track_prefs keeps the hash it had before the option existed
    assert runner.plan(request(tmp_path)).config_hash == "de0893b3dd"


def _track_rows(frame: pd.DataFrame) -> pd.DataFrame:
    return frame[frame["phase"] == "track"].sort_values(["step", "episode"]).reset_index(drop=True)


def test_track_prefs_rows_are_fresh_seeded_blocks_at_every_curve_step_and_the_end(tmp_path):
    from morlbench import envs
    from morlbench.envs.handle import Handle, StepCounter
    from morlbench.evaluation import evaluate

    req = request(tmp_path, track_prefs=TRACK, eval_every=200, curve_episodes=2)
    out = runner.run_one(req)
    assert out.status == "complete"
    frame = results.load_returns(out.run_dir)
    track = _track_rows(frame)
    e = 2 * TRACK_DRAWS
    assert sorted(track["step"].unique()) == [0, 200, 400]
    assert (track.groupby("step").size() == e).all() and (track["pref_id"] == 0).all()
    np.testing.assert_allclose(track[["lambda_1", "lambda_2"]].to_numpy(), np.tile(TRACK[0], (len(track), 1)))
    m = results.read_manifest(out.run_dir)
    assert m["schedule"]["track_prefs"] == [list(TRACK[0])] and m["schedule"]["track_episodes"] == e
    # By hand: block k of step 200 is the random policy reseeded with seeds.int("track", 200, k), episodes
    # on reset seeds 2k, 2k + 1 (random's act depends on its evaluation seed only).
    spec = envs.resolve("dst")
    seeds = SeedBundle(0)
    algo = registry.load("random")(registry.load("random").Config(),
                                   Handle(envs.env_info(spec), lambda: envs.make(spec), StepCounter()), seeds=seeds)
    got = track[track["step"] == 200][["G_1", "G_2"]].to_numpy().reshape(TRACK_DRAWS, 2, 2)
    for k in (0, 3, TRACK_DRAWS - 1):
        algo.begin_evaluation(seeds.int("track", 200, k))
        res = evaluate(algo.act, lambda: envs.make(spec), np.asarray(TRACK), 2, gamma=spec.gamma,
                       max_episode_steps=spec.max_episode_steps, reset_seeds=np.array([2 * k, 2 * k + 1]))
        np.testing.assert_array_equal(res.returns[0], got[k])
    assert len({tuple(r) for r in got.reshape(-1, 2)}) > 1  # the blocks are not one rollout repeated


def test_track_rows_survive_resume_and_leave_the_normal_report_unchanged(tmp_path, monkeypatch):
    from morlbench.reports import load

    kw = {"eval_every": 120, "track_prefs": TRACK}
    plain = runner.run_one(request(tmp_path / "plain", eval_every=120))
    ref = runner.run_one(request(tmp_path / "ref", **kw))
    monkeypatch.setenv("MORLBENCH_FAULT", "raise@200")
    assert runner.run_one(request(tmp_path / "cut", **kw)).status == "failed"
    monkeypatch.delenv("MORLBENCH_FAULT")
    cut = runner.run_one(request(tmp_path / "cut", **kw))
    assert cut.status == "complete" and results.read_manifest(cut.run_dir)["resumes"]
    pd.testing.assert_frame_equal(_track_rows(results.load_returns(cut.run_dir)),
                                  _track_rows(results.load_returns(ref.run_dir)))
    assert len(_track_rows(results.load_returns(ref.run_dir))) > 0
    # Everything but the track rows is the untracked run's; the report's metrics and curves are identical.
    other = results.load_returns(ref.run_dir)
    pd.testing.assert_frame_equal(other[other["phase"] != "track"].reset_index(drop=True),
                                  results.load_returns(plain.run_dir))
    frames = []
    for root in ("plain", "ref"):
        store = load.load_store(tmp_path / root)
        frames.append((load.run_metric_frame(store).drop(columns=["label"], errors="ignore"),
                       load.curve_frame(store).drop(columns=["label"], errors="ignore")))
    pd.testing.assert_frame_equal(frames[0][0], frames[1][0])
    pd.testing.assert_frame_equal(frames[0][1], frames[1][1])


def test_track_prefs_usage_errors(tmp_path):
    with pytest.raises(runner.UsageError, match="summing to 1"):
        runner.plan(request(tmp_path, track_prefs=((0.7, 0.7),)))
    # entries of another dimension do not apply (one sweep list serves envs of several dimensions)
    assert len(runner.plan(request(tmp_path, track_prefs=((0.2, 0.3, 0.5),))).track_prefs) == 0
    res = invoke([f"--results={tmp_path}", "run", "--algo=random", "--env=dst", "--budget=400",
                  "--track-prefs=0.2,0.3,0.5"])
    assert res.exit_code == 2 and "dst has 2 objectives" in res.stderr
    res = invoke([f"--results={tmp_path}", "run", "--algo=random", "--env=dst", "--budget=400", "--track-prefs=a,b"])
    assert res.exit_code == 2 and "invalid --track-prefs" in res.stderr
    with pytest.raises(sweep.SweepError, match="list of preferences"):
        sweep.parse_sweep('algos = ["random"]\nenvs = ["dst"]\n[run]\ntrack_prefs = [0.7, 0.3]\n', name="x",
                          source="x.toml")


def test_the_z_tsne_sweep_records_z_and_tracks_only_two_objective_envs(tmp_path):
    entries = sweep.load_sweep("z-tsne").expand(tmp_path)
    assert {(e.request.env, e.label) for e in entries} == {
        (env, label) for env in ("humanoid2d", "walker2d", "hopper3d", "ant3d") for label in ("morl-fb", "gaussian-z")}
    for e in entries:
        assert e.request.overrides["record_z"] > 0
        assert e.request.overrides.get("z_sampling", "preference-guided") == (
            "gaussian" if e.label == "gaussian-z" else "preference-guided")
        p = runner.plan(e.request)
        assert len(p.track_prefs) == (1 if p.spec.reward_dim == 2 else 0)


# ---------------------------------------------------------------------------- the report


def _zstore(root: Path, n: int = 60) -> Path:
    """Two complete rows on a 2-objective env with recorded z (one clustered in two modes, one spread on
    the sphere) and tracked returns at three steps."""
    rng = np.random.default_rng(0)
    centres = rng.standard_normal((2, 8)) * 3
    for algo, chash in (("morl-fb", "pg"), ("fb", "gz")):
        run = write_run(root, "toy", algo, 0, two_objective(3.0, 2.0), PREFS2,
                        schedule={"track_prefs": [[0.7, 0.3]], "track_episodes": 4}, chash=chash)
        if algo == "morl-fb":
            z = centres[rng.integers(0, 2, n)] + 0.3 * rng.standard_normal((n, 8))
        else:
            z = rng.standard_normal((n, 8))
        z = (np.sqrt(8) * z / np.linalg.norm(z, axis=1, keepdims=True)).astype(np.float32)
        kind = np.full(n, 2, dtype=np.int8)
        kind[:5] = 0  # warm-up z: left out of the pool
        buf = io.BytesIO()
        np.savez(buf, z=z, step=np.arange(n), kind=kind, seen=np.asarray(10 * n), capacity=np.asarray(n),
                 probe_prefs=np.array([[1.0, 0.0], [0.0, 1.0]], np.float32), probe_z=z[5:7],
                 probe_step=np.asarray(1000))
        results.atomic_write_bytes(run / "artifacts" / "z.npz", buf.getvalue())
        frame = results.load_returns(run)
        track = [results.returns_frame(s, "track", np.array([[0.7, 0.3]]), np.array([0]),
                                       rng.normal(s / 100, 1.0, (1, 4, 2)), np.zeros((1, 4, 2)), np.ones((1, 4)))
                 for s in (0, 500, 1000)]
        results.atomic_write_parquet(run / results.RETURNS, pd.concat([frame, *track], ignore_index=True))
    return root


def _inked(png: Path) -> float:
    from PIL import Image

    pixels = np.asarray(Image.open(png).convert("RGB"), dtype=np.int16)
    return float(np.any(pixels < 200, axis=2).mean())


class _Out:
    """The report output an extra-section module writes through (``reports.build._Output``'s interface)."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir, self.files = out_dir, []

    def text(self, rel: str, text: str) -> None:
        results.atomic_write_text(self.out_dir / rel, text)
        self.files.append(rel)

    def table(self, stem: str, csv_text: str | None, md: str, tex: str) -> None:
        for ext, text in (("csv", csv_text), ("md", md), ("tex", tex)):
            if text is not None:
                self.text(f"tables/{stem}.{ext}", text)


def test_report_sections_from_the_store_alone(tmp_path, monkeypatch):
    """Everything but the t-SNE itself (importing scikit-learn alone takes seconds; the slow end-to-end test
    runs the real one): the embedding is stubbed by the first two coordinates, so pooling, subsampling,
    the probe rows and the files are checked by hand."""
    from morlbench.reports import load, zdist
    from morlbench.reports.build import EXTRA_MODULES, ExtraContext

    assert "zdist" in EXTRA_MODULES
    embedded = []
    monkeypatch.setattr(zdist, "embed", lambda pts, seed=0: embedded.append(pts.copy()) or pts[:, :2].copy())
    out = tmp_path / "report"
    store = load.load_store(_zstore(tmp_path / "store"), allow_mixed=True)
    ctx = ExtraContext(out=_Out(out), store=store, metric_frame=pd.DataFrame(), reps=10, seed=0, plots=True)
    z_section, stage_section = zdist.sections(ctx)
    assert [c for c, _ in z_section.figures] and z_section.figures[0][1] == "plots/zdist_toy.png"
    assert stage_section.figures[0][1] == "plots/stages_toy.png"
    for stem in ("zdist_toy", "stages_toy"):
        png = out / "plots" / f"{stem}.png"
        assert png.is_file() and _inked(png) > 0.02, stem
        assert f"plots/{stem}.pdf" in ctx.out.files
    rows = {r["row"]: r for r in pd.read_csv(out / "tables" / "zdist.csv").to_dict("records")}
    assert set(rows) == {"fb", "morl-fb"}
    assert rows["morl-fb"]["z_pool"] == 55 and rows["morl-fb"]["z_kept"] == 60 and rows["morl-fb"]["z_seen"] == 600
    assert rows["morl-fb"]["mean_pairwise_cos"] > 0.3 > abs(rows["fb"]["mean_pairwise_cos"])
    coords = pd.read_csv(out / "tables" / "zdist_tsne.csv")
    assert len(coords) == 2 * (55 + 2) and set(coords["kind"]) == {"z", "probe"}
    # one embedding per env pooling both rows and their probes: fb's z, fb's probes, morl-fb's z, its probes
    (pooled,) = embedded
    with np.load(next((tmp_path / "store").rglob("gz/seed-0")) / "artifacts" / "z.npz") as f:
        np.testing.assert_allclose(pooled[:55], f["z"][5:])  # warm-up rows (the first 5) left out
        np.testing.assert_allclose(pooled[55:57], f["probe_z"])
    probe = coords[(coords["kind"] == "probe") & (coords["row"] == "fb")]
    np.testing.assert_allclose(probe[["x", "y"]].to_numpy(), pooled[55:57, :2], rtol=1e-6)
    tracked = pd.read_csv(out / "tables" / "tracked_returns.csv")
    assert len(tracked) == 2 * 3 * 4 and sorted(tracked["step"].unique()) == [0, 500, 1000]
    # without plots: the tables, no figures
    bare = ExtraContext(out=_Out(tmp_path / "bare"), store=store, metric_frame=pd.DataFrame(), reps=10, seed=0,
                        plots=False)
    assert all(not s.figures for s in zdist.sections(bare)) and not (tmp_path / "bare" / "plots").exists()


def test_report_helpers_by_hand():
    from morlbench.reports import zdist

    u = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    assert zdist.mean_pairwise_cosine(u) == pytest.approx((0 + 2 * np.sqrt(0.5)) / 3)
    assert zdist.stages(list(range(10)), 4) == [0, 3, 6, 9]
    assert zdist.stages([5, 1, 3], 6) == [1, 3, 5]
    # the KDE by its formula: mean over points of N(x; p_i, Σ·n^(-1/3))
    pts = np.array([[0.0, 0.0], [2.0, 0.5], [0.5, 1.5], [1.0, 1.0], [3.0, 2.0]])
    at = np.array([[0.3, 0.2], [2.5, 1.0]])
    cov = np.cov(pts.T) * len(pts) ** (-1 / 3)
    inv, det = np.linalg.inv(cov), np.linalg.det(cov)
    expect = [np.mean([np.exp(-0.5 * (x - p) @ inv @ (x - p)) / (2 * np.pi * np.sqrt(det)) for p in pts])
              for x in at]
    np.testing.assert_allclose(zdist.kde(pts, at), expect, rtol=1e-10)


def test_report_has_no_z_section_without_recorded_z(tmp_path):
    from morlbench.reports.build import build_report

    root = tmp_path / "store"
    write_run(root, "toy", "morl-fb", 0, two_objective(3.0, 2.0), PREFS2)
    out = tmp_path / "report"
    build_report(root, out, reps=100, seed=0, plots=False)
    assert not (out / "tables" / "zdist.csv").exists() and not (out / "tables" / "tracked_returns.csv").exists()
    assert "z distributions" not in (out / "index.html").read_text()


@pytest.mark.slow
def test_end_to_end_z_tsne_smoke_runs_give_inked_figures(tmp_path):
    """morl-fb and its Gaussian-z variant on walker2d, recording z and tracking λ = [0.7, 0.3], then the report."""
    from morlbench.reports.build import build_report

    root = tmp_path / "runs"
    for sampling in ("preference-guided", "gaussian"):
        tiny = {"start_steps": 200, "batch_size": 32, "hidden_dim": 32, "feature_dim": 16, "z_dim": 8,
                "inference_size": 64, "record_z": 200, "z_sampling": sampling}
        req = request(root, algo="morl-fb", env="walker2d", budget=800, preset="smoke", overrides=tiny,
                      eval_protocol="smoke", eval_prefs=4, eval_every=400, curve_prefs=2, label=sampling,
                      track_prefs=TRACK)
        assert runner.run_one(req).status == "complete"
    out = tmp_path / "report"
    build_report(root, out, reps=100, seed=0, allow_mixed=True)
    html = (out / "index.html").read_text()
    for stem in ("zdist_walker2d", "stages_walker2d"):
        assert _inked(out / "plots" / f"{stem}.png") > 0.02, stem
        assert f"plots/{stem}.png" in html
    tracked = pd.read_csv(out / "tables" / "tracked_returns.csv")
    assert sorted(tracked["step"].unique()) == [0, 400, 800]
    coords = pd.read_csv(out / "tables" / "zdist_tsne.csv")
    assert set(coords["row"]) == {"morl-fb@preference-guided [custom]", "morl-fb@gaussian [custom]"}
    assert np.isfinite(coords[["x", "y"]].to_numpy()).all() and coords[["x", "y"]].std().min() > 1.0
    # the embedding is reproducible (fixed random_state)
    from morlbench.reports import zdist

    pts = np.random.default_rng(0).standard_normal((60, 8))
    np.testing.assert_array_equal(zdist.embed(pts), zdist.embed(pts))
