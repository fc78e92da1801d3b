"""n_jobs: parallel fitting and batch synthesis give exactly the serial results.

The serial code paths are the reference: every parallel result is compared
with them bit for bit (nothing here is statistical, so there are no
tolerances). joblib's loky workers are started once for the module and
reused.
"""
import dataclasses
import warnings

import numpy as np
import pytest
from joblib import parallel_config

from bayeshead import InputError, save_corpus
from bayeshead.bayes.sampler import sample_takes
from bayeshead.cli import build_parser, main
from bayeshead.models import ClusterHMMSet
from bayeshead.models import _baum_welch as bw
from bayeshead.models import cluster_hmm as ch
from bayeshead.synthesis.batch import sample_batch, sentence_seeds, synthesize_batch
from bayeshead.synthesis.export import write_takes
from bayeshead.synthesis.synthesizer import HeadMotionSynthesizer
from bayeshead.synthetic import generate_corpus

K = 4


@pytest.fixture(scope="module")
def corpus():
    return generate_corpus(n_sentences=4, rng=11)  # 16 utterances, about 45 s of speech


@pytest.fixture(scope="module")
def serial(corpus):
    return HeadMotionSynthesizer(K, rng=0).fit(corpus)


@pytest.fixture(scope="module")
def inputs(corpus):
    return [u.prosody for u in corpus], [u.emotion for u in corpus], [u.motion.shape[0] for u in corpus]


def _assert_same_model(a: HeadMotionSynthesizer, b: HeadMotionSynthesizer):
    meta_a, arr_a = a.to_arrays()
    meta_b, arr_b = b.to_arrays()
    assert meta_a == meta_b
    assert arr_a.keys() == arr_b.keys()
    for key in arr_a:
        x, y = np.asarray(arr_a[key]), np.asarray(arr_b[key])
        assert x.dtype == y.dtype and x.shape == y.shape, key
        assert x.tobytes() == y.tobytes(), f"{key} differs"


def _assert_same_result(a, b):
    """Two Synthesis or two Takes objects equal field by field, bit for bit."""
    assert type(a) is type(b)
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if dataclasses.is_dataclass(x):
            _assert_same_result(x, y)
        elif isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), f.name
        else:
            assert x == y, f.name


# ---------------------------------------------------------------------------
# fitting


@pytest.mark.reproducibility
def test_fit_is_bit_identical_for_any_n_jobs(corpus, serial):
    _assert_same_model(serial, HeadMotionSynthesizer(K, rng=0).fit(corpus, n_jobs=2))


def test_fit_follows_a_joblib_backend_context_and_really_splits(corpus, serial, monkeypatch):
    calls = []
    real = ch._train_batch

    def spy(settings, datasets, names):
        calls.append(len(datasets))
        return real(settings, datasets, names)

    monkeypatch.setattr(ch, "_train_batch", spy)  # a thread backend runs it in this process
    with parallel_config(backend="threading", n_jobs=2):
        model = HeadMotionSynthesizer(K, rng=0).fit(corpus)  # n_jobs=None: the context decides
    fallback = model.hmms_.fallback_
    n_models = int((fallback == 0).sum()) + int(np.any(fallback == 1, axis=0).sum())  # own + pooled per cluster
    assert len(calls) == 2 and sum(calls) == n_models
    _assert_same_model(serial, model)


def _segments(seed: int) -> dict:
    """Four clusters of 6-D segments of different sizes and means (all models train)."""
    gen = np.random.default_rng(seed)
    out = {}
    for k, n in enumerate([30, 18, 25, 12]):
        out[("neutral", k)] = [gen.normal(loc=k, size=(int(gen.integers(4, 15)), 6)) for _ in range(n)]
    return out


def test_early_stop_warnings_reach_the_caller_in_model_order(monkeypatch):
    data = _segments(3)
    failing = sum(a.shape[0] for a in data[("neutral", 2)])
    assert failing not in [sum(a.shape[0] for a in data[("neutral", k)]) for k in (0, 1, 3)]
    real = bw._pomegranate_m_step

    def fail_for_cluster_2(hmm, X32, *args, **kwargs):
        return None if X32.shape[0] == failing else real(hmm, X32, *args, **kwargs)

    monkeypatch.setattr(bw, "_pomegranate_m_step", fail_for_cluster_2)
    kw = dict(min_segments=1, min_frames=1)
    with pytest.warns(UserWarning) as serial_record:
        serial = ClusterHMMSet(**kw).fit(data, n_clusters=4)
    with parallel_config(backend="threading"), pytest.warns(UserWarning) as parallel_record:
        parallel = ClusterHMMSet(**kw).fit(data, n_clusters=4, n_jobs=2)
    messages = [str(w.message) for w in serial_record]
    # both stages (single Gaussian, then the mixtures) stop at their start
    assert len(messages) == 2 and all("cluster=2" in m and "after 0 iterations" in m for m in messages)
    assert [str(w.message) for w in parallel_record] == messages
    assert all(w.filename == __file__ for w in list(serial_record) + list(parallel_record))
    for key, value in serial.to_arrays().items():
        assert value.tobytes() == parallel.to_arrays()[key].tobytes(), key
    assert not serial.converged_[0, 2] and serial.converged_[0, [0, 1, 3]].all()


def test_balanced_batches_cover_every_model_once(rng):
    for n_batches in (2, 3, 5):
        costs = rng.integers(1, 1000, size=23).tolist()
        batches = ch._balance(costs, n_batches)
        assert len(batches) == n_batches and all(b == sorted(b) for b in batches)
        assert sorted(i for b in batches for i in b) == list(range(len(costs)))
        # each job goes to the lightest batch, so the heaviest batch was the lightest before its
        # last job: max load - min load <= that job's cost <= the largest cost
        loads = [sum(costs[i] for i in b) for b in batches]
        assert max(loads) - min(loads) <= max(costs)
    assert ch._balance([5, 7], 2) == [[1], [0]]


# ---------------------------------------------------------------------------
# batch synthesis and sampling


@pytest.mark.reproducibility
def test_batch_output_is_bit_identical_for_any_n_jobs(serial, inputs):
    pros, emos, frames = inputs
    one = synthesize_batch(serial, pros, emos, n_frames=frames, rng=5)
    two = synthesize_batch(serial, pros, emos, n_frames=frames, rng=5, n_jobs=2)
    assert len(one) == len(two) == len(pros)
    for a, b in zip(one, two):
        _assert_same_result(a, b)
    kw = dict(mode="posterior", temperature=1.5, rng=6)
    one = sample_batch(serial, pros, emos, 3, **kw)
    two = sample_batch(serial, pros, emos, 3, n_jobs=2, **kw)
    for a, b in zip(one, two):
        _assert_same_result(a, b)
    assert not np.array_equal(one[0].angles[0], one[0].angles[1])  # the takes really are random


@pytest.mark.reproducibility
def test_a_sentence_depends_only_on_the_seed_and_its_index(serial, inputs):
    pros, emos, _ = inputs
    n = len(pros)
    full = synthesize_batch(serial, pros, emos, rng=5)
    # the simple path: one synthesize call with the sentence's own seed
    seeds = sentence_seeds(range(n), rng=5)
    for i in (0, 7, n - 1):
        _assert_same_result(full[i], serial.synthesize(pros[i], emos[i], rng=np.random.default_rng(seeds[i])))
    # a piece of the batch, and the batch reversed, keeping each sentence's index
    tail = synthesize_batch(serial, pros[9:], emos[9:], rng=5, indices=range(9, n), n_jobs=2)
    for a, b in zip(full[9:], tail):
        _assert_same_result(a, b)
    backwards = synthesize_batch(serial, pros[::-1], emos[::-1], rng=5, indices=range(n - 1, -1, -1))
    for a, b in zip(full, backwards[::-1]):
        _assert_same_result(a, b)
    # changing one sentence changes nothing else
    other = list(pros)
    other[3] = pros[4]
    changed = synthesize_batch(serial, other, emos, rng=5)
    for i in set(range(n)) - {3}:
        _assert_same_result(full[i], changed[i])
    # the same for takes, against sample_takes
    takes = sample_batch(serial, pros, emos, 2, rng=8, indices=range(100, 100 + n))
    seeds = sentence_seeds(range(100, 100 + n), rng=8)
    _assert_same_result(takes[5], sample_takes(serial, pros[5], emos[5], 2, rng=np.random.default_rng(seeds[5])))


def test_sentence_seeds_are_spawned_children_of_one_root():
    seeds = sentence_seeds([4, 0, 2], rng=9)
    root = np.random.SeedSequence(int(np.random.default_rng(9).integers(2**63)))
    children = root.spawn(5)
    for seed, i in zip(seeds, [4, 0, 2]):
        np.testing.assert_array_equal(seed.generate_state(4), children[i].generate_state(4))
    with pytest.raises(InputError, match="appears more than once"):
        sentence_seeds([1, 2, 1], rng=0)
    with pytest.raises(InputError, match="indices"):
        sentence_seeds([0, -1], rng=0)


def test_progress_bar(serial, inputs, capsys):
    pros, emos, _ = inputs
    synthesize_batch(serial, pros[:3], emos[:3], rng=0, progress=True)
    err = capsys.readouterr().err
    assert "synthesis" in err and "3/3" in err


# ---------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize("bad", [0, "x", 1.5, True])
def test_bad_n_jobs_is_a_clear_error(bad, serial, corpus, inputs):
    pros, emos, _ = inputs
    with pytest.raises(InputError, match=r"n_jobs: expected None or a non-zero integer.*got"):
        HeadMotionSynthesizer(K).fit(corpus, n_jobs=bad)
    with pytest.raises(InputError, match="n_jobs"):
        ClusterHMMSet().fit(_segments(0), n_clusters=4, n_jobs=bad)
    with pytest.raises(InputError, match="n_jobs"):
        synthesize_batch(serial, pros, emos, n_jobs=bad)
    with pytest.raises(InputError, match="n_jobs"):
        sample_batch(serial, pros, emos, 2, n_jobs=bad)


def test_bad_batches_name_the_sentence(serial, inputs):
    pros, emos, frames = inputs
    with pytest.raises(InputError, match="emotions: expected one entry per sentence"):
        synthesize_batch(serial, pros, emos[:-1])
    with pytest.raises(InputError, match="prosodies: got one array"):
        synthesize_batch(serial, pros[0], "anger")
    with pytest.raises(InputError, match=r"emotions\[2\].*unknown emotion"):
        synthesize_batch(serial, pros[:3], ["anger", "sad", "bored"])
    with pytest.raises(InputError, match=r"prosodies\[1\].*shape"):
        synthesize_batch(serial, [pros[0], pros[1][:, :4]], "anger")
    bad = pros[2].copy()
    bad[3, 0] = np.nan
    with pytest.raises(InputError, match=r"prosodies\[2\].*NaN"):
        sample_batch(serial, [pros[0], pros[1], bad], "anger")
    # raised in a worker (threads: a failed task makes joblib kill its loky processes, and restarting
    # them would cost the next test seconds)
    with parallel_config(backend="threading"), pytest.raises(InputError, match=r"sentence 1: n_frames"):
        synthesize_batch(serial, pros[:2], emos[:2], n_frames=[frames[0], 3 * frames[1]], n_jobs=2)
    with pytest.raises(InputError, match="indices: expected one index per sentence"):
        synthesize_batch(serial, pros[:2], emos[:2], indices=[0])
    assert synthesize_batch(serial, [], "anger") == []


# ---------------------------------------------------------------------------
# command line


def test_cli_fit_and_synth_all_with_n_jobs(corpus, serial, inputs, tmp_path):
    path = tmp_path / "c.nc"
    save_corpus(corpus, path)
    model_dir = tmp_path / "m"
    argv = ["fit", str(path), "-o", str(model_dir), "--clusters", str(K), "--test-fraction", "0", "--n-jobs", "2"]
    assert main(argv) == 0
    _assert_same_model(serial, HeadMotionSynthesizer.load(model_dir))

    out = tmp_path / "out"
    argv = ["synth", str(model_dir), "--corpus", str(path), "--all", "-o", str(out), "--n-jobs", "2", "--no-plot",
            "--seed", "4"]
    assert main(argv) == 0
    pros, emos, frames = inputs
    speakers = [u.speaker for u in corpus]
    expected = sample_batch(serial, pros, emos, 1, mode="map", n_frames=frames, speakers=speakers, rng=4)
    for u, takes in zip(corpus, expected):
        ref = write_takes(tmp_path / "ref" / u.utterance_id, takes.angles)
        for f in ref:
            assert (out / u.utterance_id / f.name).read_bytes() == f.read_bytes()
    assert (out / "batch.json").is_file()

    assert main(["synth", str(model_dir), "--corpus", str(path), "--utterance", corpus[0].utterance_id,
                 "-o", str(tmp_path / "o1"), "--n-jobs", "2"]) == 1  # --n-jobs needs --all
    assert main(["synth", str(model_dir), "--corpus", str(path), "--all", "--utterance", corpus[0].utterance_id,
                 "-o", str(tmp_path / "o2")]) == 1


def test_cli_n_jobs_option_values():
    parser = build_parser()
    assert parser.parse_args(["calibrate", "m", "c.nc", "--n-jobs", "2"]).n_jobs == 2
    assert parser.parse_args(["fit", "c.nc", "-o", "m", "--n-jobs", "-1"]).n_jobs == -1
    assert parser.parse_args(["fit", "c.nc", "-o", "m"]).n_jobs is None
    for bad in ("0", "x"):
        with pytest.raises(SystemExit) as exc, warnings.catch_warnings():
            parser.parse_args(["fit", "c.nc", "-o", "m", "--n-jobs", bad])
        assert exc.value.code == 2


# ---------------------------------------------------------------------------
# a dask.distributed cluster (optional: skipped without dask)


@pytest.mark.reproducibility
def test_batch_on_a_dask_cluster_equals_serial(serial, inputs):
    distributed = pytest.importorskip("distributed")
    pros, emos, _ = inputs
    expected = sample_batch(serial, pros, emos, 2, rng=12)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0")
    with cluster, distributed.Client(cluster), parallel_config(backend="dask"):
        got = sample_batch(serial, pros, emos, 2, rng=12, n_jobs=-1)
    for a, b in zip(expected, got):
        _assert_same_result(a, b)
