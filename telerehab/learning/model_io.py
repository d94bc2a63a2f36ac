"""Save and load Gaussian mixture models as versioned plain-array ``.npz`` files (never pickle).

File format ``telerehab.gmm`` version 1: a zip of ``.npy`` arrays readable by
``numpy.load(path, allow_pickle=False)`` without this package. Exactly these keys:

======================  ==========================  ==========================================
key                     dtype, shape                meaning
======================  ==========================  ==========================================
``format``              unicode, ()                 ``"telerehab.gmm"``
``format_version``      int64, ()                   ``1``
``priors``              float64, (K,)               mixing weights, > 0, sum 1
``means``               float64, (K, D)             component means
``covariances``         float64, (K, D, D)          symmetric positive-definite covariances
``dim_names``           unicode, (D,)               unique dimension names
``units``               unicode, (D,)               unit of each dimension
``metadata``            unicode, (1,)               one JSON object (free-form provenance)
======================  ==========================  ==========================================
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from telerehab.data.npz import load_npz
from telerehab.errors import ModelFileError
from telerehab.learning.errors import InvalidModelError
from telerehab.learning.gaussian_mixture import GaussianMixtureModel

FORMAT_NAME = "telerehab.gmm"
FORMAT_VERSION = 1
SUPPORTED_VERSIONS = (1,)
_KEYS = (
    "format",
    "format_version",
    "priors",
    "means",
    "covariances",
    "dim_names",
    "units",
    "metadata",
)
_MAX_MEMBER_BYTES = 256 * 1024 * 1024  # refuse absurd arrays before decompressing them


def save_gmm(
    path: str | os.PathLike[str],
    model: GaussianMixtureModel,
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Write a model atomically: a temporary file in the same folder, fsync, then ``os.replace``.

    A crash leaves either the previous file or the new one, never a partial file.

    Args:
        path: destination, conventionally ending in ``.npz`` (used as given, never extended).
        model: the model to store.
        metadata: free-form JSON-serialisable provenance (participant, seed, config, software
            version…); stored as one JSON object.

    Returns:
        The path written.

    Raises:
        ModelFileError: metadata not JSON-serialisable, or the file cannot be written.
    """
    dest = Path(path)
    try:
        meta_json = json.dumps(dict(metadata or {}), allow_nan=False, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise ModelFileError(f"{dest}: metadata is not JSON-serialisable: {exc}") from exc
    arrays: dict[str, NDArray[Any]] = {
        "format": np.array(FORMAT_NAME),
        "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
        "priors": np.ascontiguousarray(model.priors, dtype=np.float64),
        "means": np.ascontiguousarray(model.means, dtype=np.float64),
        "covariances": np.ascontiguousarray(model.covariances, dtype=np.float64),
        "dim_names": np.array(model.dim_names, dtype=np.str_),
        "units": np.array(model.units, dtype=np.str_),
        "metadata": np.array([meta_json], dtype=np.str_),
    }
    tmp_name: str | None = None
    try:
        with tempfile.NamedTemporaryFile(
            dir=dest.parent, prefix=f".{dest.name}.", suffix=".tmp", delete=False
        ) as tmp:
            tmp_name = tmp.name
            np.savez(tmp, allow_pickle=False, **arrays)
            tmp.flush()
            os.fsync(tmp.fileno())
        os.replace(tmp_name, dest)
        tmp_name = None
        _fsync_dir(dest.parent)
    except OSError as exc:
        raise ModelFileError(f"{dest}: cannot write model file: {exc}") from exc
    finally:
        if tmp_name is not None:
            Path(tmp_name).unlink(missing_ok=True)
    return dest


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return  # not supported on this platform/filesystem; the rename itself is atomic
    try:
        os.fsync(fd)
    except OSError:
        pass  # some filesystems refuse fsync on directories; durability is best effort there
    finally:
        os.close(fd)


def _read_arrays(src: Path) -> dict[str, NDArray[Any]]:
    return load_npz(
        src,
        _KEYS,
        ModelFileError,
        _keys_problem,
        noun="model file",
        max_member_bytes=_MAX_MEMBER_BYTES,
    )


def _keys_problem(missing: list[str], extra: list[str]) -> str | None:
    if missing:
        return f"missing key(s) {', '.join(missing)}; a {FORMAT_NAME} file has {', '.join(_KEYS)}"
    if extra:
        return (
            f"unexpected key(s) {', '.join(extra)}; a {FORMAT_NAME} file has "
            f"exactly {', '.join(_KEYS)}"
        )
    return None


def _scalar_str(src: Path, arrays: Mapping[str, NDArray[Any]], key: str) -> str:
    a = arrays[key]
    if a.dtype.kind != "U" or a.size != 1:
        raise ModelFileError(f"{src}: {key} must be one unicode string, got {a.dtype} {a.shape}")
    return str(a.reshape(()).item())


def _float_array(
    src: Path, arrays: Mapping[str, NDArray[Any]], key: str, ndim: int
) -> NDArray[np.float64]:
    a = arrays[key]
    if a.dtype.kind != "f" or a.ndim != ndim:
        raise ModelFileError(
            f"{src}: {key} must be a {ndim}-D float array, got dtype {a.dtype} shape {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(a))[0])
        raise ModelFileError(f"{src}: {key} has non-finite values (first at index {bad})")
    return a.astype(np.float64)


def _str_tuple(src: Path, arrays: Mapping[str, NDArray[Any]], key: str) -> tuple[str, ...]:
    a = arrays[key]
    if a.dtype.kind != "U" or a.ndim != 1:
        raise ModelFileError(f"{src}: {key} must be a 1-D unicode array, got {a.dtype} {a.shape}")
    return tuple(str(s) for s in a.tolist())


def load_gmm(path: str | os.PathLike[str]) -> tuple[GaussianMixtureModel, dict[str, Any]]:
    """Read and validate a model file written by :func:`save_gmm`.

    Every failure — missing file, truncated or corrupted archive, wrong format or version,
    missing or extra keys, wrong dtype or shape, NaN, priors not summing to 1, a covariance
    that is not symmetric positive definite, invalid metadata JSON — raises
    :class:`~telerehab.errors.ModelFileError` whose message starts with the file name.

    Args:
        path: the ``.npz`` file.

    Returns:
        ``(model, metadata)``.

    Raises:
        ModelFileError: as above.
    """
    src = Path(path)
    arrays = _read_arrays(src)
    fmt = _scalar_str(src, arrays, "format")
    if fmt != FORMAT_NAME:
        raise ModelFileError(f"{src}: format is {fmt!r}, expected {FORMAT_NAME!r}")
    ver = arrays["format_version"]
    if ver.dtype.kind not in "iu" or ver.size != 1:
        raise ModelFileError(
            f"{src}: format_version must be one integer, got {ver.dtype} {ver.shape}"
        )
    version = int(ver.reshape(()).item())
    if version not in SUPPORTED_VERSIONS:
        raise ModelFileError(
            f"{src}: format_version {version} is not supported (supported: "
            f"{', '.join(map(str, SUPPORTED_VERSIONS))})"
        )
    priors = _float_array(src, arrays, "priors", 1)
    means = _float_array(src, arrays, "means", 2)
    covs = _float_array(src, arrays, "covariances", 3)
    names = _str_tuple(src, arrays, "dim_names")
    units = _str_tuple(src, arrays, "units")
    meta_text = _scalar_str(src, arrays, "metadata")
    try:
        metadata = json.loads(meta_text)
    except ValueError as exc:
        raise ModelFileError(f"{src}: metadata is not valid JSON: {exc}") from exc
    if not isinstance(metadata, dict):
        raise ModelFileError(
            f"{src}: metadata must be a JSON object, got {type(metadata).__name__}"
        )
    try:
        model = GaussianMixtureModel(priors, means, covs, names, units)
    except InvalidModelError as exc:
        raise ModelFileError(f"{src}: invalid model: {exc}") from exc
    return model, metadata
