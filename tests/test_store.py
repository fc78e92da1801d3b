"""Model folders are data only, versioned and tamper-evident."""
import io
import json
import pickle

import numpy as np
import pytest

from bayeshead import FileFormatError, InputError
from bayeshead.models.store import MODEL_FORMAT_VERSION, arrays_digest, read_model_dir, write_model_dir


class _Boom:
    def __reduce__(self):  # would run code if unpickled
        return (exec, ("raise SystemExit('pickle executed')",))


def _write(tmp_path, arrays=None, meta=None):
    d = tmp_path / "m"
    d.mkdir()
    write_model_dir(d, meta or {"settings": {"k": 3}}, arrays or {"a": np.arange(5.0), "b": np.eye(2, dtype=int)})
    return d


@pytest.mark.reproducibility
def test_round_trip_bit_identical(tmp_path):
    d = _write(tmp_path)
    meta, arrays = read_model_dir(d)
    assert meta["settings"] == {"k": 3} and meta["format_version"] == MODEL_FORMAT_VERSION
    assert arrays["a"].tobytes() == np.arange(5.0).tobytes()
    assert meta["model_id"] == arrays_digest(arrays)


def test_object_arrays_refused_on_write(tmp_path):
    with pytest.raises(InputError, match="not numeric"):
        _write(tmp_path, arrays={"x": np.array([object()], dtype=object)})


def test_pickle_inside_npz_is_refused(tmp_path):
    d = _write(tmp_path)
    buf = io.BytesIO()
    np.savez(buf, a=np.array([_Boom()], dtype=object), allow_pickle=True)
    (d / "arrays.npz").write_bytes(buf.getvalue())
    with pytest.raises(FileFormatError, match="pickled"):
        read_model_dir(d)


def test_raw_pickle_file_is_refused(tmp_path):
    d = _write(tmp_path)
    (d / "arrays.npz").write_bytes(pickle.dumps(_Boom()))
    with pytest.raises(FileFormatError, match="arrays.npz"):
        read_model_dir(d)


def test_version_kind_and_tampering(tmp_path):
    d = _write(tmp_path)
    meta = json.loads((d / "model.json").read_text())
    meta["format_version"] = 99
    (d / "model.json").write_text(json.dumps(meta))
    with pytest.raises(FileFormatError, match="version 99"):
        read_model_dir(d)
    meta["format_version"], meta["bayeshead_file"] = MODEL_FORMAT_VERSION, "corpus"
    (d / "model.json").write_text(json.dumps(meta))
    with pytest.raises(FileFormatError, match="not a bayeshead model"):
        read_model_dir(d)
    meta["bayeshead_file"] = "model"
    meta["model_id"] = "0" * 64
    (d / "model.json").write_text(json.dumps(meta))
    with pytest.raises(FileFormatError, match="model_id"):
        read_model_dir(d)


@pytest.mark.parametrize("what", ["missing", "file", "empty_dir", "bad_json", "truncated"])
def test_broken_folders(tmp_path, what):
    d = tmp_path / "m"
    if what == "file":
        d.write_text("x")
    elif what == "empty_dir":
        d.mkdir()
    elif what in ("bad_json", "truncated"):
        d = _write(tmp_path)
        if what == "bad_json":
            (d / "model.json").write_text("{not json")
        else:
            data = (d / "arrays.npz").read_bytes()
            (d / "arrays.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(FileFormatError):
        read_model_dir(d)
