"""The benchmark suite keeps running: ``benchmarks/run.py --quick`` end to end, and its helpers.

The quick run measures every target at small sizes (its numbers are not
checked: they depend on the machine and its load); what is checked is that
every section ran and that results.json / results.md have the documented
schema and agree with each other.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "benchmarks"
SECTIONS = {"hmm_training", "decoding", "squad", "synthesis", "calibration", "scaling"}
MACHINE_KEYS = {"cpu", "cores", "python", "numpy", "torch", "pomegranate", "hmmlearn", "numpy-quaternion"}


@pytest.fixture(scope="module")
def common():
    sys.path.insert(0, str(BENCH))
    try:
        import _common

        yield _common
    finally:
        sys.path.remove(str(BENCH))


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    proc = subprocess.run(
        [sys.executable, str(BENCH / "run.py"), "--quick", "--output", str(out)],
        capture_output=True, text=True, timeout=600, cwd=REPO,
    )
    return proc, out


def test_quick_run_succeeds(quick_run):
    proc, out = quick_run
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (out / "results.json").is_file() and (out / "results.md").is_file()
    assert not any(p.name.endswith(".tmp") for p in out.iterdir()), "a temporary file was left behind"


def test_results_json_schema(quick_run):
    proc, out = quick_run
    res = json.loads((out / "results.json").read_text())
    assert res["quick"] is True
    assert MACHINE_KEYS <= set(res["machine"]), set(res["machine"])
    assert res["failed_sections"] == []
    assert set(res["details"]) == SECTIONS
    assert {t["section"] for t in res["targets"]} <= SECTIONS
    # every section but calibration (whose module may be absent) measures something
    measured = {t["section"] for t in res["targets"] if t["measured"] is not None}
    assert SECTIONS - {"calibration"} <= measured, measured
    for t in res["targets"]:
        assert {"name", "measured", "unit", "target", "met"} <= set(t), t
        assert isinstance(t["name"], str) and t["name"]
        assert t["measured"] is None or (isinstance(t["measured"], float) and math.isfinite(t["measured"]))
        assert t["target"] == f"{t['comparison']} {t['threshold']:g}"
        if t["measured"] is None:
            assert t["met"] is None or t["met"] is False, t
            assert t["note"], "a target without a value must say why"
        else:
            ok = t["measured"] <= t["threshold"] if t["comparison"] == "<=" else t["measured"] >= t["threshold"]
            assert t["met"] in (ok, False), t  # False also when the run itself failed (e.g. no convergence)


def test_results_md_lists_every_target(quick_run):
    proc, out = quick_run
    res = json.loads((out / "results.json").read_text())
    md = (out / "results.md").read_text()
    rows = [line for line in md.splitlines() if line.startswith("| ") and not line.startswith("| target")]
    assert len(rows) == len(res["targets"])
    for t, row in zip(res["targets"], rows):
        assert row.startswith(f"| {t['name']} |")
        status = {True: "| met", False: "| **missed**", None: "| not measured"}[t["met"]]
        assert status in row
    assert md.strip().splitlines()[-1] in proc.stdout  # the table is printed too


def test_decoding_paths_agree_with_hmmlearn(quick_run):
    # an exact check that does not depend on timing: same composite, same emissions
    _, out = quick_run
    d = json.loads((out / "results.json").read_text())["details"]
    assert d["decoding"]["paths_identical"] is True
    assert d["squad"]["max_angle_difference_deg"] < 1e-6


def test_target_met_logic(common):
    assert common.at_most("a", 1.0, 1.0, "s").met is True
    assert common.at_most("a", 1.5, 1.0, "s").met is False
    assert common.at_least("a", 0.5, 1.0, "x").met is False
    assert common.at_least("a", None, 1.0, "x").met is None
    assert common.at_most("a", 0.1, 1.0, "s", failed=True).met is False
    assert common.at_most("a", float("nan"), 1.0, "s").to_json()["measured"] is None


def test_power_law_exponent(common, rng):
    n = np.array([160, 320, 640, 1280])
    assert common.power_law_exponent(n, 3e-3 * n**1.0) == pytest.approx(1.0, abs=1e-12)
    assert common.power_law_exponent(n, 2.0 * n**1.5) == pytest.approx(1.5, abs=1e-12)
    # multiplicative noise of sd s on 4 points moves the slope by about s / sd(log n) ~ s
    noisy = 5.0 * n ** 1.2 * np.exp(rng.normal(scale=1e-3, size=n.size))
    assert common.power_law_exponent(n, noisy) == pytest.approx(1.2, abs=1e-2)


def test_best_of_keeps_warmup_apart(common):
    calls = []
    t = common.best_of(lambda: calls.append(1), repeats=4, warmup=2)
    assert len(calls) == 6 and len(t.times) == 4 and len(t.warmup) == 2
    assert t.best == min(t.times)


def test_ceiling_rerenders_the_corpus_and_orders_its_variants():
    """benchmarks/ceiling.py: the held-out recordings re-render bit for bit (checked inside, a
    RuntimeError otherwise), and the 3-angle ceiling's first canonical correlation is at least its
    pitch angle's alone (a CCA with more columns cannot be lower)."""
    sys.path.insert(0, str(BENCH))
    try:
        import ceiling
    finally:
        sys.path.remove(str(BENCH))
    res = ceiling.measure(seed=2007, n_sentences=16)
    assert set(res) == {"neutral", "sadness", "happiness", "anger"}
    for r in res.values():
        assert r["n"] >= 2
        assert r["ceiling"] >= r["pitch_only"] - 1e-12
        assert all(0.0 <= r[k] <= 1.0 + 1e-12 for k in (*ceiling.VARIANTS, "other_recording"))


def test_bench_live_quality_and_cost_on_a_few_blocks(demo_model, tmp_path, monkeypatch):
    """benchmarks/bench_live.py's measurements on two sentences: the rows and groups it reports, a
    figure, and a measured lag (audio pushed minus pose time) that never exceeds the declared delay."""
    sys.path.insert(0, str(BENCH))
    try:
        import bench_live
    finally:
        sys.path.remove(str(BENCH))
    monkeypatch.setattr(bench_live, "LOOKAHEADS", (0.0, 0.5))
    items = bench_live._wavs(1, tmp_path)
    items = [items[0], next(i for i in items if bench_live._group(i[0]) == "crema_d")]
    q = bench_live.quality(demo_model, items)
    assert q["n_sentences"] == 2 and [r["lookahead_s"] for r in q["rows"]] == [0.0, 0.5]
    for row in q["rows"]:
        assert set(bench_live.GROUPS) <= set(row)
        assert 0.0 <= row["cca_min"] <= row["cca_median"] <= 1.0 + 1e-12
        assert row["table1_max_abs_dev"] == max(abs(v) for v in row["table1_rel_dev"].values())
    bench_live.figure(q, tmp_path / "live_quality.png")
    assert (tmp_path / "live_quality.png").stat().st_size > 0
    c = bench_live.cost(demo_model, 2.0)
    assert c["blocks"] == (2 * 16000 - 1600 + 159) // 160
    assert 0.0 < c["measured_max_lag_s"] <= c["delay_s"] + 1e-9
    assert c["median_ms"] <= c["p99_ms"] <= c["max_ms"]
    seg = np.array(c["segment_mean_ms"])  # equal stretches: their mean is the overall mean (to the split's rounding)
    assert seg.size == 5 and min(seg) <= c["mean_ms"] <= max(seg)
    np.testing.assert_allclose(c["streams_per_core_segments"], 10.0 / seg)


def _import_bench(name):
    sys.path.insert(0, str(BENCH))
    try:
        return __import__(name)
    finally:
        sys.path.remove(str(BENCH))


def _passing_emotion():
    """An evaluate --json emotion entry that meets every criterion of benchmarks/oracle.py."""
    est = lambda mean, se=0.01: {"mean": mean, "se": se, "n": 10}  # noqa: E731
    return {
        "metrics": {
            "segments_per_second": {"model": est(10.0), "recorded": est(10.0)},
            "velocity_sd_ratio": {"model": est(1.0)},
        },
        "paired": {
            "cca": {"mismatched_prosody": est(0.2), "random_walk": est(0.2), "other_recording": est(0.2),
                    "ridge": est(0.0)},
            "bas": {"random_walk": est(0.01), "still": est(0.01)},
            "fd": {"random_walk": est(-1.0)},
            "fd_velocity": {"random_walk": est(-1.0)},
        },
    }


@pytest.mark.parametrize(
    "criterion, path, value",
    [
        ("margin", ("paired", "cca", "mismatched_prosody", "mean"), 0.1 + 3 * 0.01 - 1e-9),
        ("cca_above_walk", ("paired", "cca", "random_walk", "se"), 0.2 / 3 + 1e-9),
        ("cca_above_other", ("paired", "cca", "other_recording", "mean"), 0.03),
        ("cca_vs_ridge", ("paired", "cca", "ridge", "mean"), -0.03 - 1e-9),
        ("bas", ("paired", "bas", "still", "mean"), 0.0),
        ("fd", ("paired", "fd", "random_walk", "mean"), 0.0),
        ("fd_velocity", ("paired", "fd_velocity", "random_walk", "mean"), 0.5),
        ("segments_per_second", ("metrics", "segments_per_second", "model", "mean"), 11.5 + 1e-6),
        ("velocity_sd", ("metrics", "velocity_sd_ratio", "model", "mean"), 0.85 - 1e-9),
    ],
)
def test_oracle_criteria_each_fail_alone_past_its_threshold(criterion, path, value):
    """benchmarks/oracle.py's criteria: all met by the passing entry; moving one number just past its
    threshold fails that criterion and no other."""
    oracle = _import_bench("oracle")
    ok = _passing_emotion()
    assert set(oracle.criteria(ok)) == set(oracle.CRITERIA) and all(oracle.criteria(ok).values())
    bad = _passing_emotion()
    node = bad
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    met = oracle.criteria(bad)
    assert [c for c, v in met.items() if not v] == [criterion]


def test_oracle_stand_in_keeps_the_baselines_and_draws_the_process(demo_model, demo_split):
    """benchmarks/oracle.py's stand-in for the model in evaluate: the baselines (the walk, the other
    recording, the ridge) score exactly as in the model's own evaluation; the ceiling is deterministic
    (its takes equal its output); process draws are fresh motion for the same speech (their prosody is
    checked inside), differ between takes, and come out of evaluate's gain stage unchanged."""
    from bayeshead.evaluation.evaluate import _with_gains, evaluate

    oracle = _import_bench("oracle")
    corpus, _, test = demo_split
    kw = {"n_takes": 2, "n_bootstrap": 0}
    own = evaluate(demo_model, corpus, **kw).protocol.emotions
    ceil = oracle.ProcessSynthesizer(demo_model, test, oracle._process(2007, 40, "ceiling", 0))
    draw = oracle.ProcessSynthesizer(demo_model, test, oracle._process(2007, 40, "draw", 0))
    for stand_in, deterministic in ((ceil, True), (draw, False)):
        res = evaluate(stand_in, corpus, **kw).protocol.emotions
        for e, r in res.items():
            for s in ("random_walk", "other_recording", "ridge"):
                np.testing.assert_array_equal(r.per_sentence["cca"][s], own[e].per_sentence["cca"][s])
            np.testing.assert_array_equal(r.per_sentence["bas"]["recorded"], own[e].per_sentence["bas"]["recorded"])
            div = r.per_sentence["diversity"]["takes"]
            assert np.all(div == 0.0) if deterministic else np.all(div > 0.0)
            if deterministic:
                np.testing.assert_allclose(r.per_sentence["cca"]["takes"], r.per_sentence["cca"]["model"], atol=1e-12)
    u = test[0]
    motion = oracle._process(2007, 40, "draw", 0)(u, np.random.default_rng(5))
    assert motion.shape == u.motion.shape and not np.array_equal(motion, u.motion)
    gains = np.array([1.3, 0.7, 2.0])
    scaled = oracle.ProcessSynthesizer(demo_model, test, oracle._process(2007, 40, "draw", 0), {u.emotion: gains})
    syn = scaled.synthesize(u.prosody, u.emotion, n_frames=u.motion.shape[0], rng=np.random.default_rng(5))
    np.testing.assert_allclose(_with_gains(syn, gains).angles, motion, rtol=0, atol=1e-12)
