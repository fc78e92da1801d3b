"""The model folder: data only, versioned, written atomically.

A fitted model is a folder::

    MODEL/
      model.json     kind, format version, settings, labels, provenance, model_id
      arrays.npz     every numeric parameter (plain arrays; loaded with allow_pickle=False)
      *.nc           optional posteriors (arviz InferenceData as netCDF), each
                     tagged with the model_id it belongs to

``model_id`` is the SHA-256 of the array contents, so a posterior stored for
one model is recognised as foreign when loaded with another. Loading never
executes code: JSON, npz without pickles, and netCDF.

Format versions: 2 (written now) added the synthesis method, the decoder's
insertion term and the pose regression; version 1 folders (the paper's
method only) are still read (:data:`READABLE_FORMAT_VERSIONS`), and the
model class fills in what they lack.
"""
from __future__ import annotations

import hashlib
import io
import json
import zipfile
from pathlib import Path

import numpy as np

from bayeshead._errors import FileFormatError, InputError

MODEL_FORMAT_VERSION = 2
READABLE_FORMAT_VERSIONS = (1, 2)
"""Versions :func:`read_model_dir` accepts (it returns ``format_version`` in the metadata)."""
_KIND = "model"
_ALLOWED_DTYPES = "biuf"  # bool, signed/unsigned int, float


def arrays_digest(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over names, dtypes, shapes and bytes of the arrays (sorted by name)."""
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _check_arrays(arrays: dict) -> dict[str, np.ndarray]:
    out = {}
    for name, a in arrays.items():
        arr = np.asarray(a)
        if arr.dtype.kind not in _ALLOWED_DTYPES:
            raise InputError(f"model array {name!r}: dtype {arr.dtype} is not numeric (only bool/int/float are stored)")
        out[name] = arr
    return out


def write_model_dir(folder: Path, meta: dict, arrays: dict) -> str:
    """Write ``model.json`` and ``arrays.npz`` into an (empty, temporary) folder; return model_id."""
    arrays = _check_arrays(arrays)
    model_id = arrays_digest(arrays)
    from bayeshead import __version__

    full = {
        "bayeshead_file": _KIND,
        "format_version": MODEL_FORMAT_VERSION,
        "bayeshead_version": __version__,
        "model_id": model_id,
        **meta,
    }
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _write(folder / "arrays.npz", buf.getbuffer())
    _write(folder / "model.json", (json.dumps(full, indent=2, allow_nan=False) + "\n").encode("utf-8"))
    return model_id


def _write(path: Path, data) -> None:
    try:
        with open(path, "wb") as fh:
            fh.write(data)
    except OSError as exc:  # a failed write() (full disk) does not say which file
        if exc.filename is None:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise


def read_model_dir(path) -> tuple[dict, dict[str, np.ndarray]]:
    """Read and validate a model folder; return (meta, arrays)."""
    path = Path(path)
    if not path.exists():
        raise FileFormatError(f"{path}: no such model folder")
    if not path.is_dir():
        raise FileFormatError(f"{path}: not a model folder (bayeshead models are folders with model.json and arrays.npz)")
    meta_path, arr_path = path / "model.json", path / "arrays.npz"
    if not meta_path.is_file() or not arr_path.is_file():
        raise FileFormatError(f"{path}: not a bayeshead model folder (model.json and arrays.npz expected)")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FileFormatError(f"{meta_path}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict) or meta.get("bayeshead_file") != _KIND:
        raise FileFormatError(f"{meta_path}: not a bayeshead model file")
    version = meta.get("format_version")
    if type(version) is not int or version not in READABLE_FORMAT_VERSIONS:  # JSON true == 1 in Python
        readable = ", ".join(str(v) for v in READABLE_FORMAT_VERSIONS)
        raise FileFormatError(
            f"{meta_path}: model format version {version!r}; this bayeshead reads versions {readable}"
            " (refit the model with this version)"
        )
    try:
        with np.load(arr_path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except ValueError as exc:
        if "pickle" in str(exc):  # numpy refuses object arrays without allow_pickle: a crafted file
            raise FileFormatError(f"{arr_path}: contains non-numeric (pickled) data; refusing to load") from None
        raise FileFormatError(f"{arr_path}: not a readable npz archive ({exc})") from None
    except (OSError, zipfile.BadZipFile, EOFError, KeyError) as exc:
        raise FileFormatError(f"{arr_path}: not a readable npz archive ({type(exc).__name__}: {exc})") from None
    for name, a in arrays.items():
        if a.dtype.kind not in _ALLOWED_DTYPES:
            raise FileFormatError(f"{arr_path}: array {name!r} has dtype {a.dtype}; expected numeric data")
    digest = arrays_digest(arrays)
    if meta.get("model_id") != digest:
        raise FileFormatError(f"{path}: arrays.npz does not match model.json (model_id differs: corrupt or edited)")
    return meta, arrays
