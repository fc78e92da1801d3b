"""Corpus data model and its netCDF file."""
import h5py
import numpy as np
import pytest

from bayeshead import Corpus, FileFormatError, InputError, Utterance, load_corpus, save_corpus
from bayeshead.data.corpus import CORPUS_FORMAT_VERSION, corpus_to_dataset


def _corpus(rng, n=8, markers=True):
    utts = []
    for i in range(n):
        utts.append(
            Utterance(
                utterance_id=f"u{i:02d}",
                emotion=["neu", "Sad", "happy", "ANGRY"][i % 4],
                motion=rng.normal(size=(100 + 7 * i, 3)),
                prosody=rng.normal(size=(50 + 4 * i, 6)) if i % 3 else None,
                speaker=f"spk{i % 2}",
                sentence=f"s{i // 4}",
                audio=f"audio/u{i}.wav" if i % 2 else None,
                markers=rng.normal(size=(100 + 7 * i, 5, 3)) if (markers and i == 2) else None,
            )
        )
    return Corpus(utts, name="test")


def test_emotion_aliases_are_canonical(rng):
    c = _corpus(rng)
    assert [u.emotion for u in c][:4] == ["neutral", "sadness", "happiness", "anger"]


def test_round_trip_is_exact(rng, tmp_path):
    c = _corpus(rng)
    p = tmp_path / "c.nc"
    save_corpus(c, p)
    back = load_corpus(p)
    assert back == c
    assert back.name == "test"
    for a, b in zip(c, back):
        assert a.motion.tobytes() == b.motion.tobytes()
        assert a.prosody.shape == b.prosody.shape
    # audio relative to the corpus file resolves to the same absolute path
    # when the corpus was built in the same folder
    assert back[1].audio.endswith("audio/u1.wav")


def test_round_trip_audio_under_file_folder(rng, tmp_path):
    u = Utterance("a", "neutral", np.zeros((4, 3)), audio=tmp_path / "w" / "a.wav")
    save_corpus(Corpus([u]), tmp_path / "c.nc")
    moved = tmp_path / "moved"
    moved.mkdir()
    (tmp_path / "c.nc").rename(moved / "c.nc")
    back = load_corpus(moved / "c.nc")
    assert back[0].audio == str(moved / "w" / "a.wav")  # stored relative to the file


def test_select_and_split(rng):
    c = _corpus(rng, n=16, markers=False)
    assert len(c.select(emotion="sad")) == 4
    assert len(c.select(speaker="spk0", emotion=["neutral", "anger"])) == 4
    train, test = c.split(test_fraction=0.25, rng=3)
    assert set(train.sentences).isdisjoint(test.sentences)
    assert len(train) + len(test) == len(c)
    again = c.split(test_fraction=0.25, rng=3)
    assert again[0].ids == train.ids
    others = {tuple(c.split(test_fraction=0.25, rng=s)[1].sentences) for s in range(20)}
    assert len(others) > 1


def test_duplicate_ids_rejected():
    u = Utterance("x", "neutral", np.zeros((3, 3)))
    with pytest.raises(InputError, match="appears twice"):
        Corpus([u, u])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(motion=np.zeros((5, 2))), "shape"),
        (dict(motion=np.array([[0, np.nan, 0]] * 3)), "NaN"),
        (dict(motion=np.array([[0, np.inf, 0]] * 3)), "NaN or inf"),
        (dict(emotion="bored"), "unknown emotion 'bored'"),
        (dict(prosody=np.zeros((4, 5))), "prosody"),
        (dict(utterance_id=""), "utterance_id"),
    ],
)
def test_utterance_validation(kwargs, match):
    base = dict(utterance_id="x", emotion="neutral", motion=np.zeros((5, 3)))
    base.update(kwargs)
    with pytest.raises(InputError, match=match):
        Utterance(**base)


def test_arrays_are_read_only(rng):
    u = _corpus(rng)[0]
    with pytest.raises(ValueError):
        u.motion[0, 0] = 1.0


def test_truncated_file_is_a_clear_error(rng, tmp_path):
    p = tmp_path / "c.nc"
    save_corpus(_corpus(rng), p)
    data = p.read_bytes()
    (tmp_path / "t.nc").write_bytes(data[: len(data) // 2])
    with pytest.raises(FileFormatError, match="t.nc"):
        load_corpus(tmp_path / "t.nc")


@pytest.mark.parametrize("content", [b"", b"not a netcdf file at all", b"\x89PNG\r\n\x1a\n" + b"0" * 100])
def test_wrong_files(tmp_path, content):
    p = tmp_path / "bad.nc"
    p.write_bytes(content)
    with pytest.raises(FileFormatError, match="bad.nc"):
        load_corpus(p)


def test_missing_file(tmp_path):
    with pytest.raises(FileFormatError, match="no such corpus file"):
        load_corpus(tmp_path / "nope.nc")


def test_wrong_version_and_kind(rng, tmp_path):
    ds = corpus_to_dataset(_corpus(rng))
    ds.attrs["format_version"] = CORPUS_FORMAT_VERSION + 1
    ds.to_netcdf(tmp_path / "v.nc", engine="h5netcdf")
    with pytest.raises(FileFormatError, match="format version"):
        load_corpus(tmp_path / "v.nc")
    ds.attrs["format_version"] = CORPUS_FORMAT_VERSION
    ds.attrs["bayeshead_file"] = "model"
    ds.to_netcdf(tmp_path / "k.nc", engine="h5netcdf")
    with pytest.raises(FileFormatError, match="not a bayeshead corpus"):
        load_corpus(tmp_path / "k.nc")


def test_unexpected_variable_rejected(rng, tmp_path):
    ds = corpus_to_dataset(_corpus(rng))
    ds["payload"] = ("x", np.arange(3))
    ds.to_netcdf(tmp_path / "x.nc", engine="h5netcdf")
    with pytest.raises(FileFormatError, match="unexpected variable"):
        load_corpus(tmp_path / "x.nc")


def test_inconsistent_lengths_rejected(rng, tmp_path):
    p = tmp_path / "c.nc"
    save_corpus(_corpus(rng), p)
    with h5py.File(p, "r+") as f:
        f["motion_length"][0] += 1
    with pytest.raises(FileFormatError, match="motion_length"):
        load_corpus(p)


def test_save_is_atomic_and_respects_force(rng, tmp_path):
    p = tmp_path / "c.nc"
    c = _corpus(rng)
    save_corpus(c, p)
    before = p.read_bytes()
    with pytest.raises(InputError, match="exists"):
        save_corpus(c, p, force=False)
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["c.nc"]  # no temp files left
