"""Tests of the Table I statistics (bayeshead.analysis)."""
from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from bayeshead import EMOTIONS, Corpus, InputError, Utterance
from bayeshead.analysis import (
    ANOVA_STATISTICS,
    SENTENCE_FEATURES,
    AnalysisWarning,
    compare_emotions,
    first_canonical_correlation,
    lda_leave_one_out,
    mean_range,
    motion_at_prosody_rate,
    motion_coefficient,
    motion_prosody_cca,
    per_sentence_statistics,
    plot_table_one,
    sentence_features,
    table_one,
    velocity_stats,
)
from bayeshead.analysis.table import jackknife_motion_coefficient_se

RATE = 120


@pytest.fixture
def rng():
    return np.random.default_rng(20070301)


def sine_motion(amplitudes, *, freq=1.0, periods=3, rate=RATE, phase=0.0, extra=0):
    """A (T, 3) sine on each angle, same frequency and phase, integer periods (+ extra frames)."""
    t = np.arange(int(periods * rate / freq) + extra) / rate
    return np.outer(np.sin(2 * np.pi * freq * t + phase), np.asarray(amplitudes, dtype=float))


def random_sentences(rng, n, *, lo=50, hi=200, scale=1.0):
    return [rng.normal(rng.normal(0, 5, 3), scale, (int(rng.integers(lo, hi)), 3)) for _ in range(n)]


# ----------------------------------------------------------------------------
# Descriptive statistics
# ----------------------------------------------------------------------------
def test_sine_statistics_match_closed_forms():
    amp = np.array([3.0, 1.5, 0.5])
    x = sine_motion(amp, freq=1.0, periods=4)
    # Over whole periods with 120 samples per period the discrete means of sin
    # and sin^2 are exactly 0 and 1/2, and the samples include the peaks
    # (t = 0.25 s and 0.75 s), so these hold to rounding.
    np.testing.assert_allclose(motion_coefficient([x]), amp / np.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(mean_range([x]), 2 * amp, rtol=1e-12)

    # |x_t - x_{t-1}| * rate = |a| * w * sinc(w dt / 2) * |cos(w (t - dt / 2))|.
    # Continuous means: E|cos| = 2/pi, E cos^2 = 1/2. The discrete average is a
    # midpoint rule with h = 2 pi / 120; its error for |cos| (|f''| <= 1, kinks
    # off the grid) is below h^2 / 24 ~ 1.1e-4, so rtol 1e-3 is safe. One extra
    # frame makes the differences cover whole periods.
    w, dt = 2 * np.pi, 1 / RATE
    peak = np.linalg.norm(amp) * w * np.sin(w * dt / 2) / (w * dt / 2)
    v = velocity_stats([sine_motion(amp, freq=1.0, periods=4, extra=1)], rate=RATE)
    assert v.mean == pytest.approx(peak * 2 / np.pi, rel=1e-3)
    assert v.std == pytest.approx(peak * np.sqrt(0.5 - 4 / np.pi**2), rel=1e-3)


def test_motion_coefficient_matches_brute_force(rng):
    sents = random_sentences(rng, 7)
    num, den = np.zeros(3), 0
    for m in sents:
        for d in range(3):
            mean = sum(m[t, d] for t in range(len(m))) / len(m)
            num[d] += sum((m[t, d] - mean) ** 2 for t in range(len(m)))
        den += len(m)
    np.testing.assert_allclose(motion_coefficient(sents), np.sqrt(num / den), rtol=1e-12)
    # pooling is not the mean of per-sentence stds when lengths differ
    assert not np.allclose(motion_coefficient(sents), np.mean([m.std(axis=0) for m in sents], axis=0), rtol=1e-6)


def test_range_velocity_and_features_match_loops(rng):
    sents = random_sentences(rng, 5)
    np.testing.assert_allclose(mean_range(sents), np.mean([m.max(0) - m.min(0) for m in sents], axis=0))
    v = np.concatenate([[np.sqrt(np.sum((m[t] - m[t - 1]) ** 2)) * RATE for t in range(1, len(m))] for m in sents])
    got = velocity_stats(sents)
    assert got.mean == pytest.approx(v.mean(), rel=1e-12) and got.std == pytest.approx(v.std(), rel=1e-12)
    mean, std = got  # unpacks like a tuple
    assert (mean, std) == (got.mean, got.std)

    f = sentence_features(sents)
    assert f.shape == (5, 15) and len(SENTENCE_FEATURES) == 15
    for j, name in enumerate(SENTENCE_FEATURES):
        angle, stat = name.split("_")
        d = ("pitch", "yaw", "roll").index(angle)
        expect = {"mean": np.mean, "std": np.std, "range": np.ptp, "max": np.max, "min": np.min}[stat]
        np.testing.assert_allclose(f[:, j], [expect(m[:, d]) for m in sents])

    per = per_sentence_statistics(sents)
    np.testing.assert_allclose(per["range_yaw"], [np.ptp(m[:, 1]) for m in sents])
    np.testing.assert_array_equal(per["n_frames"], [len(m) for m in sents])


def test_bad_motion_inputs():
    with pytest.raises(InputError, match=r"motions\[1\].*shape"):
        motion_coefficient([np.zeros((5, 3)), np.zeros((5, 2))])
    with pytest.raises(InputError, match="NaN"):
        mean_range([np.full((5, 3), np.nan)])
    with pytest.raises(InputError, match="at least one"):
        motion_coefficient([])
    with pytest.raises(InputError, match="rate"):
        velocity_stats([np.zeros((5, 3))], rate=0)
    # one-frame sentences: no velocity, no crash, no RuntimeWarning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        v = velocity_stats([np.zeros((1, 3))])
    assert np.isnan(v.mean) and np.isnan(v.std)


def test_jackknife_se_matches_leave_one_out_loop(rng):
    sents = random_sentences(rng, 6)
    std = np.array([m.std(axis=0) for m in sents])
    got = jackknife_motion_coefficient_se(std, [len(m) for m in sents])
    loo = np.array([motion_coefficient(sents[:i] + sents[i + 1 :]) for i in range(6)])
    expect = np.sqrt(5 / 6 * np.sum((loo - loo.mean(0)) ** 2, axis=0))
    np.testing.assert_allclose(got, expect, rtol=1e-10)


# ----------------------------------------------------------------------------
# Canonical correlation
# ----------------------------------------------------------------------------
def _latent_pair(rng, n, rho):
    """X (n, 2), Y (n, 3) whose population first canonical correlation is rho.

    X = [s + c e1, e2] A, Y = [s + c e3, e4, e5] B with s, e ~ N(0, 1): only the
    first columns are correlated, corr = 1 / (1 + c^2); invertible mixing A, B
    does not change canonical correlations.
    """
    c = np.sqrt(1 / rho - 1)
    s = rng.normal(size=n)
    x = np.column_stack([s + c * rng.normal(size=n), rng.normal(size=n)])
    y = np.column_stack([s + c * rng.normal(size=n), rng.normal(size=n), rng.normal(size=n)])
    a, b = rng.normal(size=(2, 2)) + 2 * np.eye(2), rng.normal(size=(3, 3)) + 2 * np.eye(3)
    return x @ a + rng.normal(0, 10, 2), y @ b + rng.normal(0, 10, 3)


def test_cca_population_value(rng):
    n, rho = 4000, 0.6
    x, y = _latent_pair(rng, n, rho)
    # SE of a sample correlation ~ (1 - rho^2) / sqrt(n) = 0.010; maximising over
    # directions adds a positive bias of order (p q) / (2 n rho) ~ 1e-3.
    se = (1 - rho**2) / np.sqrt(n)
    assert first_canonical_correlation(x, y) == pytest.approx(rho, abs=4 * se + 6 / (2 * n * rho))


def test_cca_matches_covariance_formula_and_sklearn(rng):
    from sklearn.cross_decomposition import CCA

    x, y = _latent_pair(rng, 500, 0.7)
    got = first_canonical_correlation(x, y)
    # textbook: largest eigenvalue of Sxx^-1 Sxy Syy^-1 Syx is rho^2
    c = np.cov(np.column_stack([x, y]).T)
    sxx, syy, sxy = c[:2, :2], c[2:, 2:], c[:2, 2:]
    ev = np.linalg.eigvals(np.linalg.solve(sxx, sxy) @ np.linalg.solve(syy, sxy.T))
    assert got == pytest.approx(np.sqrt(np.max(ev.real)), abs=1e-10)
    u, v = CCA(n_components=1, max_iter=10000, tol=1e-12).fit(x, y).transform(x, y)
    assert got == pytest.approx(abs(np.corrcoef(u[:, 0], v[:, 0])[0, 1]), abs=1e-6)
    # symmetric, invariant to affine maps of the columns
    assert first_canonical_correlation(y, x) == pytest.approx(got, abs=1e-12)
    assert first_canonical_correlation(x * [1e-6, 1e6] + 3, y) == pytest.approx(got, abs=1e-10)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), p=st.integers(1, 4), q=st.integers(1, 6), n=st.integers(15, 60))
def test_cca_property_range_and_invariance(seed, p, q, n):
    g = np.random.default_rng(seed)
    x, y = g.normal(size=(n, p)), g.normal(size=(n, q))
    y[:, 0] += g.normal() * x[:, 0]
    r = first_canonical_correlation(x, y)
    assert 0.0 <= r <= 1.0
    # invertible linear maps (well conditioned) and shifts leave it unchanged
    a, b = g.normal(size=(p, p)) + 3 * np.eye(p), g.normal(size=(q, q)) + 3 * np.eye(q)
    assert first_canonical_correlation(x @ a + 5.0, y @ b - 2.0) == pytest.approx(r, abs=1e-8)
    # adding a column can only increase it
    assert first_canonical_correlation(np.column_stack([x, g.normal(size=n)]), y) >= r - 1e-12


def test_cca_degenerate_inputs_give_nan_with_warning(rng):
    x = rng.normal(size=(100, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.warns(AnalysisWarning, match="constant"):
            assert np.isnan(first_canonical_correlation(np.full((100, 3), 7.0), x))
        with pytest.warns(AnalysisWarning, match="constant"):
            assert np.isnan(first_canonical_correlation(x, np.ones((100, 6)) * 1e8))
        with pytest.warns(AnalysisWarning, match="too few"):
            assert np.isnan(first_canonical_correlation(x[:4], rng.normal(size=(4, 3))))
        with pytest.warns(AnalysisWarning, match="2 frames"):
            assert np.isnan(first_canonical_correlation(x[:1], x[:1]))


def test_cca_rank_deficient_uses_column_span(rng):
    x, y = _latent_pair(rng, 300, 0.5)
    full = first_canonical_correlation(x, y)
    y_dup = np.column_stack([y, y[:, 0] - 2 * y[:, 1], np.full(300, 4.0)])
    with pytest.warns(AnalysisWarning, match="rank 3 of 5"):
        assert first_canonical_correlation(x, y_dup) == pytest.approx(full, abs=1e-10)


def test_cca_bad_shapes():
    with pytest.raises(InputError, match="same number of frames"):
        first_canonical_correlation(np.zeros((5, 2)), np.zeros((6, 2)))
    with pytest.raises(InputError, match="NaN"):
        first_canonical_correlation(np.full((5, 2), np.nan), np.zeros((5, 2)))


def test_motion_at_prosody_rate_is_pair_mean():
    m = np.arange(21.0).reshape(7, 3)
    got = motion_at_prosody_rate(m)
    np.testing.assert_array_equal(got, np.vstack([(m[0] + m[1]) / 2, (m[2] + m[3]) / 2, (m[4] + m[5]) / 2, m[6]]))
    assert motion_at_prosody_rate(m[:6]).shape == (3, 3)


def test_motion_prosody_cca_lengths(rng):
    motion = rng.normal(size=(200, 3))
    pros = np.column_stack([motion_at_prosody_rate(motion) @ rng.normal(size=3), rng.normal(size=(100, 5))])
    r = motion_prosody_cca(motion, pros, utterance_id="u1")
    assert r == pytest.approx(1.0, abs=1e-10)  # the first prosody column is a linear map of the motion
    assert np.isfinite(motion_prosody_cca(motion, pros[:99], utterance_id="u1"))  # one frame off: cut
    with pytest.raises(InputError, match="utterance u7.*200 frames.*97 frames"):
        motion_prosody_cca(motion, pros[:97], utterance_id="u7")


# ----------------------------------------------------------------------------
# ANOVA and Tukey HSD
# ----------------------------------------------------------------------------
def _grouped(rng, sizes, shift=0.5):
    values, labels = [], []
    for k, (e, n) in enumerate(zip(EMOTIONS, sizes)):
        values.append(rng.normal(k * shift, 1.0, n))
        labels += [e] * n
    return np.concatenate(values), labels


def test_compare_emotions_matches_scipy(rng):
    values, labels = _grouped(rng, [6, 9, 12, 8])
    c = compare_emotions(values, labels, statistic="x")
    groups = [values[np.asarray(labels) == e] for e in EMOTIONS]
    ref = stats.f_oneway(*groups)
    assert c.F == pytest.approx(ref.statistic, rel=1e-12) and c.p == pytest.approx(ref.pvalue, rel=1e-10)
    tk = stats.tukey_hsd(*groups)
    ci = tk.confidence_interval(0.95)
    assert len(c.pairs) == 6 and c.notes == ()
    for pair in c.pairs:
        i, j = EMOTIONS.index(pair.a), EMOTIONS.index(pair.b)
        assert pair.diff == pytest.approx(tk.statistic[i, j], rel=1e-12)
        assert pair.p == pytest.approx(tk.pvalue[i, j], rel=1e-6, abs=1e-12)
        assert (pair.ci_low, pair.ci_high) == pytest.approx((ci.low[i, j], ci.high[i, j]), rel=1e-8)


def test_compare_emotions_with_one_sentence_emotion(rng):
    values, labels = _grouped(rng, [6, 1, 7, 5])
    values[0] = np.nan
    c = compare_emotions(values, labels, statistic="s")
    keep = [e for e in EMOTIONS if e != "sadness"]
    groups = [values[(np.asarray(labels) == e) & np.isfinite(values)] for e in keep]
    assert c.F == pytest.approx(stats.f_oneway(*groups).statistic, rel=1e-12)
    assert c.n == (5, 1, 7, 5)
    sad = [p for p in c.pairs if "sadness" in (p.a, p.b)]
    assert len(sad) == 3 and all(np.isnan(p.p) for p in sad)
    assert all(np.isfinite(p.p) for p in c.pairs if "sadness" not in (p.a, p.b))
    assert any("sadness has 1 value" in n for n in c.notes) and any("NaN left out" in n for n in c.notes)


def test_compare_emotions_degenerate(rng):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c = compare_emotions([1.0, 1.0, 2.0, 2.0], ["neutral", "neutral", "anger", "anger"])
        assert np.isnan(c.F) and np.isnan(c.p) and any("no variance" in n for n in c.notes)
        c = compare_emotions([1.0, 2.0, 3.0], ["neutral", "neutral", "anger"])
        assert np.isnan(c.F) and any("fewer than 2 emotions" in n for n in c.notes)
    with pytest.raises(InputError, match="labels"):
        compare_emotions([1.0, 2.0], ["neutral"])
    with pytest.raises(InputError, match="unknown emotion"):
        compare_emotions([1.0, 2.0], ["neutral", "bored"])


# ----------------------------------------------------------------------------
# LDA
# ----------------------------------------------------------------------------
def test_lda_leave_one_out_matches_sklearn(rng):
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
    from sklearn.metrics import confusion_matrix
    from sklearn.model_selection import LeaveOneOut, cross_val_predict

    sizes = [15, 12, 14, 10]
    x = np.vstack([rng.normal(k * 0.8, 1.0, (n, 5)) for k, n in enumerate(sizes)])
    labels = sum(([e] * n for e, n in zip(EMOTIONS, sizes)), [])
    y = np.repeat(np.arange(4), sizes)
    res = lda_leave_one_out(x, labels)
    ref = cross_val_predict(LinearDiscriminantAnalysis(), x, y, cv=LeaveOneOut())
    assert res.predicted == tuple(EMOTIONS[i] for i in ref)
    conf = confusion_matrix(y, ref, labels=range(4))
    np.testing.assert_array_equal(res.confusion, conf)
    np.testing.assert_allclose(res.recognition, np.diag(conf) / conf.sum(1))
    assert res.average == pytest.approx(np.mean(np.diag(conf) / conf.sum(1)))
    assert res.accuracy == pytest.approx(np.mean(ref == y))
    assert res.labels == EMOTIONS


def test_lda_with_collinear_sentence_features(rng):
    sents = [rng.normal(0, 1 + k, (80, 3)) for k in range(4) for _ in range(6)]
    labels = [e for e in EMOTIONS for _ in range(6)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = lda_leave_one_out(sentence_features(sents), labels)
    assert np.all(np.isfinite(res.recognition)) and res.confusion.sum() == 24


def test_lda_too_few_sentences(rng):
    x = rng.normal(size=(9, 4))
    labels = ["neutral"] * 4 + ["sadness"] * 4 + ["anger"]
    res = lda_leave_one_out(x, labels)
    assert res.labels == ("neutral", "sadness", "anger")
    assert np.isnan(res.recognition[2]) and np.all(np.isnan(res.confusion[2]))
    assert np.all(np.isfinite(res.recognition[:2])) and res.predicted[-1] is None
    assert any("anger has 1 sentence" in n for n in res.notes)

    res = lda_leave_one_out(x[:5], ["neutral"] * 4 + ["anger"])
    assert np.isnan(res.average) and np.all(np.isnan(res.confusion))
    assert any("fewer than 2 emotions" in n for n in res.notes)

    res = lda_leave_one_out(np.ones((6, 3)), ["neutral"] * 3 + ["anger"] * 3)
    assert np.isnan(res.average) and any("no feature varies" in n for n in res.notes)
    with pytest.raises(InputError, match="labels"):
        lda_leave_one_out(x, labels[:-1])


# ----------------------------------------------------------------------------
# Table I on hand-made corpora
# ----------------------------------------------------------------------------
AMPLITUDE = {"neutral": 1.0, "sadness": 2.0, "happiness": 3.0, "anger": 3.5}


def make_corpus(rng, per_emotion, *, prosody=True, name="handmade"):
    utts = []
    for e in EMOTIONS:
        for k in range(per_emotion.get(e, 0) if isinstance(per_emotion, dict) else per_emotion):
            n = int(rng.integers(160, 320))
            t = np.arange(n) / RATE
            freqs, phases = rng.uniform(0.3, 1.5, 3), rng.uniform(0, 2 * np.pi, 3)
            m = AMPLITUDE[e] * (np.sin(2 * np.pi * freqs * t[:, None] + phases) + rng.normal(0, 0.2, (n, 3)))
            pros = None
            if prosody:
                m60 = motion_at_prosody_rate(m)
                pros = m60 @ rng.normal(size=(3, 6)) + rng.normal(0, 2.0, (len(m60), 6)) + [200, -20, 0, 0, 0, 0]
            utts.append(Utterance(f"{e}-{k}", e, m, prosody=pros, sentence=f"s{k}"))
    return Corpus(utts, name=name)


def test_table_one_agrees_with_the_functions(rng):
    corpus = make_corpus(rng, 8)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = table_one(corpus)
    assert table.emotions == EMOTIONS and table.notes == ()
    for e in EMOTIONS:
        sub = corpus.select(emotion=e)
        motions = [u.motion for u in sub]
        row = table[e]
        cca = [motion_prosody_cca(u.motion, u.prosody, utterance_id=u.utterance_id) for u in sub]
        assert row.n_sentences == 8
        assert row.cca_mean == pytest.approx(np.mean(cca)) and row.cca_std == pytest.approx(np.std(cca, ddof=1))
        np.testing.assert_allclose(row.motion_coefficient, motion_coefficient(motions))
        np.testing.assert_allclose(row.range, mean_range(motions))
        assert (row.velocity_mean, row.velocity_std) == pytest.approx(tuple(velocity_stats(motions)))
    # higher amplitude, higher activity (amplitudes differ by >= 14 %, pooled
    # over ~2000 frames per emotion)
    mc = [table[e].motion_coefficient.mean() for e in EMOTIONS]
    assert np.all(np.diff(mc) > 0)
    assert set(table.anova) == set(ANOVA_STATISTICS)
    assert table.anova["std_pitch"].p < 1e-6
    assert table.sentences.sizes["utterance"] == 32


def test_table_one_json_schema(rng):
    corpus = make_corpus(rng, {"neutral": 4, "sadness": 3, "anger": 1})
    table = table_one(corpus)
    d = json.loads(json.dumps(table.to_json_dict(), allow_nan=False))
    assert d["schema"] == "bayeshead.table_one/1" and d["angles"] == ["pitch", "yaw", "roll"]
    assert list(d["emotions"]) == ["neutral", "sadness", "anger"]
    keys = {"n_sentences", "cca_mean", "cca_std", "motion_coefficient", "range", "velocity_mean",
            "velocity_std", "lda_recognition"}
    for e, row in d["emotions"].items():
        assert keys <= set(row)
        assert len(row["motion_coefficient"]) == 3 and len(row["range"]) == 3
    anger = d["emotions"]["anger"]
    assert anger["n_sentences"] == 1 and anger["cca_std"] is None and anger["lda_recognition"] is None
    assert d["lda_confusion"]["labels"] == ["neutral", "sadness", "anger"]
    assert d["lda_confusion"]["matrix"][2] == [None, None, None]
    assert all(isinstance(v, int) for v in d["lda_confusion"]["matrix"][0])
    assert isinstance(d["lda_average"], float)
    assert set(d["anova"]) == set(ANOVA_STATISTICS)
    a = d["anova"]["velocity_mean"]
    assert {"F", "p", "n", "means", "tukey", "notes"} <= set(a)
    assert {(t["a"], t["b"]) for t in a["tukey"]} == {("neutral", "sadness"), ("neutral", "anger"), ("sadness", "anger")}
    assert any("anger" in n for n in d["notes"])
    text = table.format()
    assert "Table I" in text and "anger" in text and "--" in text


def test_table_one_without_prosody(rng):
    corpus = make_corpus(rng, 3, prosody=False)
    table = table_one(corpus)
    d = table.to_json_dict()
    assert all(r["cca_mean"] is None for r in d["emotions"].values())
    assert d["anova"]["cca"]["F"] is None
    assert any("no prosody" in n for n in d["notes"])
    assert d["emotions"]["anger"]["motion_coefficient"][0] > 0


def test_table_one_mismatched_prosody_names_utterance(rng):
    u = Utterance("bad-1", "anger", rng.normal(size=(200, 3)), prosody=rng.normal(size=(90, 6)))
    good = make_corpus(rng, 2)
    with pytest.raises(InputError, match="bad-1"):
        table_one(Corpus(list(good) + [u]))


def test_table_one_constant_sentence_cca_is_nan_with_note(rng):
    good = make_corpus(rng, 3)
    flat = Utterance("flat", "neutral", np.zeros((120, 3)), prosody=rng.normal(size=(60, 6)))
    with pytest.warns(AnalysisWarning, match="undefined"):
        table = table_one(Corpus(list(good) + [flat]))
    assert np.isnan(float(table.sentences["cca"].sel(utterance="flat")))
    assert np.isfinite(table["neutral"].cca_mean)
    assert any("cca" in n for n in table.notes)


def test_plot_table_one_writes_a_png(rng, tmp_path):
    from matplotlib.figure import Figure

    table = table_one(make_corpus(rng, {"neutral": 3, "sadness": 3, "happiness": 1}))
    out = tmp_path / "table.png"
    fig = plot_table_one(table, out)
    assert isinstance(fig, Figure) and len(fig.axes) >= 6
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert list(tmp_path.iterdir()) == [out]  # no temporary file left behind


def test_importing_analysis_leaves_matplotlib_alone():
    code = "import sys, bayeshead.analysis; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_shipped_synthetic_corpus_reproduces_ground_truth_trends():
    """Table I on data_synthetic/corpus.nc against the generator's known trends.

    Margins are z-scores from the table's own standard errors (jackknife over
    sentences for the motion coefficient, sd/sqrt(n) for the CCA mean,
    binomial for the LDA rate), so they scale with the corpus size.
    """
    from bayeshead.demo import load_demo_corpus
    from bayeshead.synthetic.parameters import GENERATOR_TARGETS

    corpus, _ = load_demo_corpus()
    table = table_one(corpus)
    neu = table["neutral"]

    def se(a, b, angle):
        return np.hypot(a.motion_coefficient_se[angle], b.motion_coefficient_se[angle])

    # Every measured gap agrees with the generator's long-run gap within 4 SE, and the
    # ordering is asserted (one-sided z > 2.33) wherever the true gap is at least 4 SE,
    # i.e. where a 40-sentence corpus has >95 % power to show it.
    pairs = [(e, "neutral") for e in ("sadness", "happiness", "anger")]
    pairs += [("happiness", "sadness"), ("anger", "sadness")]
    checked = 0
    for hi, lo in pairs:
        for angle in range(3):
            s_err = se(table[hi], table[lo], angle)
            measured = table[hi].motion_coefficient[angle] - table[lo].motion_coefficient[angle]
            truth = GENERATOR_TARGETS[hi].motion_coefficient[angle] - GENERATOR_TARGETS[lo].motion_coefficient[angle]
            assert abs(measured - truth) < 4 * s_err, (hi, lo, angle, measured, truth)
            if truth > 4 * s_err:
                assert measured / s_err > 2.33, (hi, lo, angle)
                checked += 1
    assert checked >= 3  # the test keeps its teeth: the large (pitch) gaps are always powered
    for e in corpus.emotions:
        row = table[e]
        # the generator's CCA takes every second frame, the analysis the mean of pairs (~0.02 higher)
        target = GENERATOR_TARGETS[e].cca_mean
        assert abs(row.cca_mean - target) < 4 * row.cca_std / np.sqrt(row.n_sentences) + 0.02, e
        assert row.velocity_mean > neu.velocity_mean or e == "neutral"
    n = len(corpus)
    assert table.discriminant.average > 0.25 + 4 * np.sqrt(0.25 * 0.75 / n)
