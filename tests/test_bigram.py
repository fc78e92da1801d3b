"""Bigram prior over cluster sequences (bayeshead.models.bigram)."""
import io

import numpy as np
import pytest

from bayeshead import BayesheadError, FileFormatError, InputError
from bayeshead.models import BigramModel


def test_hand_made_counts_and_estimates():
    seqs = {"neutral": [[0, 1, 2, 1], [1, 0], [2]], "angry": [[2, 0]]}
    model = BigramModel(pseudo_count=0.5).fit(seqs, n_clusters=3)
    assert model.emotions_ == ("neutral", "anger")
    counts = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]])
    np.testing.assert_array_equal(model.counts_[0], counts)
    np.testing.assert_array_equal(model.initial_counts_[0], [1, 1, 1])
    np.testing.assert_array_equal(model.counts_[1], [[0, 0, 0], [0, 0, 0], [1, 0, 0]])
    # (counts + beta) / row sum over l != k, by hand
    expected = np.array([[0, 1.5 / 2, 0.5 / 2], [1.5 / 3, 0, 1.5 / 3], [0.5 / 2, 1.5 / 2, 0]])
    trans = np.exp(model.log_transmat("neutral"))
    np.testing.assert_allclose(trans, expected, rtol=1e-14)
    assert np.all(np.isneginf(np.diagonal(model.log_transmat_, axis1=1, axis2=2)))
    np.testing.assert_allclose(np.exp(model.log_transmat_).sum(-1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(np.exp(model.log_initial("neutral")), [1 / 3, 1 / 3, 1 / 3], rtol=1e-14)
    np.testing.assert_allclose(np.exp(model.log_initial("anger")), np.array([0.5, 0.5, 1.5]) / 2.5, rtol=1e-14)


def test_unseen_row_without_pseudo_count_is_uniform():
    model = BigramModel(pseudo_count=0).fit({"sad": [[0, 1, 0]]}, n_clusters=4)
    np.testing.assert_allclose(np.exp(model.log_transmat_[0, 2]), [1 / 3, 1 / 3, 0, 1 / 3])
    np.testing.assert_allclose(np.exp(model.log_transmat_[0, 0]), [0, 1, 0, 0])


def test_estimates_recover_known_transitions(rng):
    # Simulate segment sequences from a known zero-diagonal transition matrix.
    k = 4
    P = rng.dirichlet(np.ones(k - 1) * 3, size=k)
    trans = np.zeros((k, k))
    for i in range(k):
        trans[i, np.arange(k) != i] = P[i]
    seqs = []
    for _ in range(300):
        s = [int(rng.integers(k))]
        for _ in range(30):
            s.append(int(rng.choice(k, p=trans[s[-1]])))
        seqs.append(s)
    model = BigramModel(pseudo_count=0.5).fit({"neutral": seqs}, n_clusters=k)
    n_row = model.counts_[0].sum(1, keepdims=True)
    est = np.exp(model.log_transmat_[0])
    # each row is a multinomial proportion from n_row draws: sd sqrt(p(1-p)/n);
    # the pseudo-count shifts it by at most (k-1) beta / n. 5 sd + bias bound.
    sd = np.sqrt(trans * (1 - trans) / n_row)
    assert np.all(np.abs(est - trans) <= 5 * sd + (k - 1) * 0.5 / n_row + 1e-12)


def test_round_trip_through_npz():
    model = BigramModel(0.25).fit({"happy": [[0, 2, 1], [1, 2]], "neu": [[2]]}, n_clusters=3)
    buf = io.BytesIO()
    np.savez(buf, **model.to_arrays())
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as f:
        back = BigramModel.from_arrays(dict(f))
    assert back.emotions_ == model.emotions_ and back.pseudo_count == 0.25
    np.testing.assert_array_equal(back.log_transmat_, model.log_transmat_)
    np.testing.assert_array_equal(back.log_initial_, model.log_initial_)
    bad = model.to_arrays()
    bad["counts"] = bad["counts"] + np.eye(3, dtype=np.int64)
    with pytest.raises(FileFormatError):
        BigramModel.from_arrays(bad)


def test_bad_inputs():
    with pytest.raises(InputError, match="consecutive"):
        BigramModel().fit({"neutral": [[0, 0, 1]]}, n_clusters=2)
    with pytest.raises(InputError, match=r"\[0, 2\)"):
        BigramModel().fit({"neutral": [[0, 2]]}, n_clusters=2)
    with pytest.raises(InputError, match="pseudo_count"):
        BigramModel(-1).fit({"neutral": [[0, 1]]}, n_clusters=2)
    with pytest.raises(InputError, match="n_clusters"):
        BigramModel().fit({"neutral": [[0, 1]]}, n_clusters=0)
    with pytest.raises(InputError, match="twice"):
        BigramModel().fit({"happy": [[0, 1]], "happiness": [[1, 0]]}, n_clusters=2)
    with pytest.raises(InputError, match="unknown emotion"):
        BigramModel().fit({"bored": [[0, 1]]}, n_clusters=2)
    with pytest.raises(BayesheadError, match="not fitted"):
        BigramModel().log_transmat("neutral")
    with pytest.raises(InputError, match="not in the training data"):
        BigramModel().fit({"neutral": [[0, 1]]}, n_clusters=2).log_initial("anger")
