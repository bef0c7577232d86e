"""Salt Cove data lookup: explicit path, REFSTATE_DFM_DATA, cache, verified download (no network)."""
from __future__ import annotations

import hashlib
import urllib.error
from pathlib import Path

import numpy as np
import pytest

from refstate_dfm import data
from refstate_dfm.data import DataError, salt_cove

NAMES = {True: "salt_cove_fractures_vertical.csv", False: "salt_cove_fractures.csv"}


@pytest.fixture
def no_env(monkeypatch, tmp_path):
    """No REFSTATE_DFM_DATA, an empty private cache, and a downloader that fails the test."""
    monkeypatch.delenv(data.ENV_DATA, raising=False)
    cache = tmp_path / "cache"
    monkeypatch.setenv(data.ENV_CACHE, str(cache))

    def no_network(url, timeout=None):
        raise AssertionError(f"unexpected download of {url}")

    monkeypatch.setattr(data, "download_bytes", no_network)
    return cache


def serve(monkeypatch, payloads: dict[str, bytes]) -> list[str]:
    """Make ``download_bytes`` return ``payloads[file name]``; returns the list of fetched URLs."""
    calls: list[str] = []

    def fake(url, timeout=None):
        calls.append(url)
        return payloads[url.rsplit("/", 1)[-1]]

    monkeypatch.setattr(data, "download_bytes", fake)
    return calls


@pytest.mark.parametrize("vertical", [True, False])
def test_shared_copies_match_the_pinned_sha256(data_dir, vertical):
    name = NAMES[vertical]
    assert hashlib.sha256((data_dir / name).read_bytes()).hexdigest() == data.SHA256[name]
    assert data.sha256_of(data_dir / name) == data.SHA256[name]


@pytest.mark.parametrize("vertical", [True, False])
def test_env_directory(data_dir, monkeypatch, no_env, vertical):
    monkeypatch.setenv(data.ENV_DATA, str(data_dir))
    assert salt_cove(vertical=vertical) == (data_dir / NAMES[vertical]).resolve()


def test_explicit_file_and_directory(data_dir, no_env):
    f = data_dir / NAMES[True]
    assert salt_cove(path=f) == f.resolve()
    assert salt_cove(path=data_dir) == f.resolve()
    assert salt_cove(vertical=False, path=str(data_dir)) == (data_dir / NAMES[False]).resolve()


def test_explicit_path_wins_over_env(data_dir, monkeypatch, no_env, tmp_path):
    monkeypatch.setenv(data.ENV_DATA, str(tmp_path / "elsewhere"))
    assert salt_cove(path=data_dir) == (data_dir / NAMES[True]).resolve()


def test_explicit_path_missing(no_env, tmp_path):
    with pytest.raises(DataError, match="nothing_here"):
        salt_cove(path=tmp_path / "nothing_here")


def test_corrupted_local_copies_are_rejected(data_dir, monkeypatch, no_env, tmp_path):
    bad = tmp_path / "bad"
    bad.mkdir()
    corrupted = bad / NAMES[True]
    corrupted.write_bytes((data_dir / NAMES[True]).read_bytes() + b"0,0,1,1\n")
    with pytest.raises(DataError) as info:
        salt_cove(path=corrupted)
    assert str(corrupted) in str(info.value) and "sha256" in str(info.value)
    monkeypatch.setenv(data.ENV_DATA, str(bad))
    with pytest.raises(DataError, match="REFSTATE_DFM_DATA"):
        salt_cove()


def test_download_into_cache_then_reuse(data_dir, monkeypatch, no_env):
    payloads = {n: (data_dir / n).read_bytes() for n in NAMES.values()}
    calls = serve(monkeypatch, payloads)
    got = salt_cove(vertical=True)
    assert got == no_env / NAMES[True] and got.read_bytes() == payloads[NAMES[True]]
    assert calls == [data.BASE_URL + NAMES[True]]
    assert data.COMMIT in calls[0] and calls[0].startswith("https://raw.githubusercontent.com/jwboth/")
    assert sorted(p.name for p in no_env.iterdir()) == [NAMES[True]]  # no temporary leftovers
    assert salt_cove(vertical=True) == got and len(calls) == 1  # the cache is used
    salt_cove(vertical=False)
    assert len(calls) == 2


def test_cache_is_used_without_network(data_dir, no_env):
    no_env.mkdir(parents=True)
    (no_env / NAMES[True]).write_bytes((data_dir / NAMES[True]).read_bytes())
    assert salt_cove() == no_env / NAMES[True]  # the failing downloader is never called


def test_xdg_cache_home(data_dir, monkeypatch, no_env, tmp_path):
    monkeypatch.delenv(data.ENV_CACHE)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert data.cache_dir() == tmp_path / "xdg" / "refstate_dfm"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert data.cache_dir() == tmp_path / "home" / ".cache" / "refstate_dfm"


def test_corrupted_download_is_rejected_and_not_cached(data_dir, monkeypatch, no_env):
    good = (data_dir / NAMES[True]).read_bytes()
    serve(monkeypatch, {NAMES[True]: good[:-10]})
    with pytest.raises(DataError) as info:
        salt_cove()
    message = str(info.value)
    assert data.BASE_URL + NAMES[True] in message and "REFSTATE_DFM_DATA" in message
    assert "sha256" in message
    assert not no_env.exists() or not any(no_env.iterdir())


def test_corrupted_cache_entry_is_fetched_again(data_dir, monkeypatch, no_env):
    good = (data_dir / NAMES[True]).read_bytes()
    no_env.mkdir(parents=True)
    (no_env / NAMES[True]).write_bytes(b"garbage")
    calls = serve(monkeypatch, {NAMES[True]: good})
    assert salt_cove().read_bytes() == good and len(calls) == 1


@pytest.mark.parametrize("error", [urllib.error.URLError("no route"), TimeoutError("timed out"),
                                   ConnectionResetError("reset")])
def test_network_failure(monkeypatch, no_env, error):
    def fail(url, timeout=None):
        raise error

    monkeypatch.setattr(data, "download_bytes", fail)
    with pytest.raises(DataError) as info:
        salt_cove(vertical=False)
    message = str(info.value)
    assert data.BASE_URL + NAMES[False] in message and "REFSTATE_DFM_DATA" in message


def test_synthetic_network_is_deterministic_and_crossing():
    a, b = data.synthetic_network(), data.synthetic_network()
    assert a.shape == (5, 4) and np.array_equal(a, b)
    x0, y0, x1, y1 = data.SYNTHETIC_REGION
    assert np.all((a[:, [0, 2]] >= x0) & (a[:, [0, 2]] <= x1))
    assert np.all((a[:, [1, 3]] >= y0) & (a[:, [1, 3]] <= y1))
    p, r = a[:, None, :2], (a[:, 2:] - a[:, :2])[:, None, :]
    q, s = a[None, :, :2], (a[:, 2:] - a[:, :2])[None, :, :]
    cross = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((q - p)[..., 0] * s[..., 1] - (q - p)[..., 1] * s[..., 0]) / cross
        u = ((q - p)[..., 0] * r[..., 1] - (q - p)[..., 1] * r[..., 0]) / cross
    crossings = np.triu((t > 0) & (t < 1) & (u > 0) & (u < 1), k=1).sum()
    assert crossings >= 5


def test_known_file_names():
    assert set(data.SALT_COVE_FILES) == set(data.SHA256) == set(NAMES.values())
    assert data.SALT_COVE_FILES[NAMES[True]] is True
    assert isinstance(data.cache_dir(), Path)
