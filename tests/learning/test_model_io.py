import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from telerehab.errors import ModelFileError
from telerehab.learning.gaussian_mixture import GaussianMixtureModel
from telerehab.learning.model_io import FORMAT_NAME, FORMAT_VERSION, load_gmm, save_gmm

from .conftest import RandomModel

META = {"participant": "P03", "modality": "TMKT", "seed": 7, "config": {"k": 6}}


@pytest.fixture
def model(random_model: RandomModel) -> GaussianMixtureModel:
    m = random_model(5, 2)
    return GaussianMixtureModel(
        m.priors, m.means, m.covariances, ("position", "velocity"), ("m", "m/s")
    )


@pytest.fixture
def saved(tmp_path: Path, model: GaussianMixtureModel) -> Path:
    return save_gmm(tmp_path / "drawer_gmm.npz", model, META)


def arrays_of(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as npz:
        return {k: npz[k] for k in npz.files}


def write_arrays(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    with path.open("wb") as fh:
        np.savez(fh, **arrays)
    return path


def test_round_trip_is_exact(saved: Path, model: GaussianMixtureModel) -> None:
    loaded, meta = load_gmm(saved)
    np.testing.assert_array_equal(loaded.priors, model.priors)
    np.testing.assert_array_equal(loaded.means, model.means)
    np.testing.assert_array_equal(loaded.covariances, model.covariances)
    assert loaded.dim_names == model.dim_names and loaded.units == model.units
    assert meta == META


def test_file_is_plain_numpy_without_pickle(saved: Path) -> None:
    arrays = arrays_of(saved)  # allow_pickle=False: readable without this package
    assert str(arrays["format"]) == FORMAT_NAME
    assert int(arrays["format_version"]) == FORMAT_VERSION
    assert arrays["dim_names"].dtype.kind == "U" and arrays["units"].dtype.kind == "U"
    assert json.loads(str(arrays["metadata"][0])) == META
    assert all(a.dtype != object for a in arrays.values())


def test_write_is_atomic_and_leaves_no_temporary(tmp_path: Path, model) -> None:
    dest = tmp_path / "m.npz"
    save_gmm(dest, model, {"v": 1})
    save_gmm(dest, model, {"v": 2})  # overwrite in place
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]
    assert load_gmm(dest)[1] == {"v": 2}


def test_failed_write_keeps_previous_file(tmp_path: Path, model) -> None:
    dest = tmp_path / "m.npz"
    save_gmm(dest, model, {"v": 1})
    with pytest.raises(ModelFileError, match="not JSON-serialisable"):
        save_gmm(dest, model, {"v": object()})
    with pytest.raises(ModelFileError, match="not JSON-serialisable"):
        save_gmm(dest, model, {"v": float("nan")})
    assert load_gmm(dest)[1] == {"v": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.npz"]
    with pytest.raises(ModelFileError, match="cannot write"):
        save_gmm(tmp_path / "missing_dir" / "m.npz", model)


@pytest.mark.parametrize("fraction", [0.0, 0.01, 0.1, 0.25, 0.5, 0.75, 0.9, 0.99])
def test_truncated_file(saved: Path, fraction: float) -> None:
    raw = saved.read_bytes()
    bad = saved.with_name("truncated.npz")
    bad.write_bytes(raw[: int(len(raw) * fraction)])
    with pytest.raises(ModelFileError, match="truncated.npz"):
        load_gmm(bad)


def test_every_truncation_and_byte_flip_gives_model_file_error(saved: Path) -> None:
    raw = saved.read_bytes()
    bad = saved.with_name("damaged.npz")
    accepted = 0
    for n in range(0, len(raw), 7):
        bad.write_bytes(raw[:n])
        with pytest.raises(ModelFileError, match="damaged.npz"):
            load_gmm(bad)
    for i in range(len(raw)):
        flipped = bytearray(raw)
        flipped[i] ^= 0xFF
        bad.write_bytes(bytes(flipped))
        try:
            load_gmm(bad)
            accepted += 1  # a flip in a field zip does not check (e.g. a timestamp)
        except ModelFileError as exc:
            assert "damaged.npz" in str(exc)
    assert accepted < len(raw) // 3


def test_flipped_data_byte_is_caught_by_crc(saved: Path) -> None:
    raw = bytearray(saved.read_bytes())
    with zipfile.ZipFile(io.BytesIO(bytes(raw))) as zf:
        info = zf.getinfo("covariances.npy")
    # Local header: 30 bytes + name + extra; flip a byte near the end of the array data.
    with saved.open("rb") as fh:
        fh.seek(info.header_offset + 26)
        name_len, extra_len = np.frombuffer(fh.read(4), dtype="<u2")
    data_start = info.header_offset + 30 + int(name_len) + int(extra_len)
    raw[data_start + info.compress_size - 3] ^= 0x01
    saved.write_bytes(bytes(raw))
    with pytest.raises(ModelFileError, match=r"drawer_gmm\.npz.*(CRC|corrupt)"):
        load_gmm(saved)


def _rewrite(saved: Path, name: str, **changes) -> Path:
    arrays = arrays_of(saved)
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        else:
            arrays[key] = value
    return write_arrays(saved.with_name(name), arrays)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"format_version": np.array(2)}, "format_version 2 is not supported"),
        ({"format_version": np.array("1")}, "format_version must be one integer"),
        ({"format": np.array("telerehab.dmp")}, "format is 'telerehab.dmp'"),
        ({"covariances": None}, "missing key.*covariances"),
        ({"metadata": None}, "missing key.*metadata"),
        ({"extra": np.zeros(2)}, "unexpected key.*extra"),
        ({"priors": np.array([0.2, 0.2, 0.2, 0.2, 0.1])}, "invalid model: priors sum to"),
        ({"means": np.full((5, 2), np.nan)}, "means has non-finite values"),
        ({"means": np.zeros((5, 2), dtype=np.int64)}, "means must be a 2-D float array"),
        ({"covariances": np.zeros((5, 2))}, "covariances must be a 3-D float array"),
        ({"dim_names": np.array([1, 2])}, "dim_names must be a 1-D unicode array"),
        ({"units": np.array(["m"])}, "units must have 2 entries"),
        ({"metadata": np.array(["{not json"])}, "metadata is not valid JSON"),
        ({"metadata": np.array(["[1, 2]"])}, "metadata must be a JSON object"),
    ],
)
def test_invalid_content(saved: Path, changes: dict, message: str) -> None:
    bad = _rewrite(saved, "bad_content.npz", **changes)
    with pytest.raises(ModelFileError, match=message) as info:
        load_gmm(bad)
    assert str(bad) in str(info.value)


def test_non_positive_definite_covariance(saved: Path) -> None:
    covs = arrays_of(saved)["covariances"].copy()
    covs[3] = [[1.0, 2.0], [2.0, 1.0]]
    bad = _rewrite(saved, "not_pd.npz", covariances=covs)
    with pytest.raises(ModelFileError, match=r"not_pd\.npz.*component 3 is not positive definite"):
        load_gmm(bad)


def test_asymmetric_covariance(saved: Path) -> None:
    covs = arrays_of(saved)["covariances"].copy()
    covs[0, 0, 1] += 0.1
    bad = _rewrite(saved, "asym.npz", covariances=covs)
    with pytest.raises(ModelFileError, match=r"asym\.npz.*component 0 is not symmetric"):
        load_gmm(bad)


def test_missing_file_pickle_and_bare_npy(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match=r"nothing\.npz: no such model file"):
        load_gmm(tmp_path / "nothing.npz")
    pickled = tmp_path / "pickled.npz"
    with pickled.open("wb") as fh:
        np.save(fh, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ModelFileError, match="pickled.npz"):
        load_gmm(pickled)
    bare = tmp_path / "bare.npz"
    with bare.open("wb") as fh:
        np.save(fh, np.zeros(3))
    with pytest.raises(ModelFileError, match=r"bare\.npz: not an \.npz archive"):
        load_gmm(bare)
    obj = tmp_path / "object_member.npz"
    with obj.open("wb") as fh:
        np.savez(fh, **{"format": np.array([{"x": 1}], dtype=object)})
    with pytest.raises(ModelFileError, match="object_member.npz"):
        load_gmm(obj)
    folder = tmp_path / "a_folder.npz"
    folder.mkdir()
    with pytest.raises(ModelFileError, match="a_folder.npz"):
        load_gmm(folder)
