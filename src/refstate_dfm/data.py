"""The Salt Cove fracture network data (Both & Berre; GitHub jwboth/porepy_equilibration, GPL-3.0).

We do not redistribute the files. :func:`salt_cove` finds them, in this order:

1. an explicit ``path`` (the file itself or the directory holding it);
2. the directory named by the environment variable ``REFSTATE_DFM_DATA``;
3. the user cache (``$REFSTATE_DFM_CACHE``, else ``$XDG_CACHE_HOME/refstate_dfm``, else
   ``~/.cache/refstate_dfm``);
4. a download from the companion repository at a pinned commit into that cache.

Every file is checked against its pinned sha256, wherever it came from.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["DataError", "SALT_COVE_FILES", "SHA256", "BASE_URL", "ENV_DATA", "ENV_CACHE",
           "salt_cove", "cache_dir", "sha256_of", "download_bytes", "synthetic_network"]

ENV_DATA = "REFSTATE_DFM_DATA"
ENV_CACHE = "REFSTATE_DFM_CACHE"
COMMIT = "5a5cc0b0367cc2726389bbbc09f61766346199a4"
BASE_URL = (f"https://raw.githubusercontent.com/jwboth/porepy_equilibration/{COMMIT}"
            "/src/porepy_equilibration/data/")
#: file name -> is it the vertical variant
SALT_COVE_FILES: dict[str, bool] = {
    "salt_cove_fractures.csv": False,
    "salt_cove_fractures_vertical.csv": True,
}
SHA256: dict[str, str] = {
    "salt_cove_fractures.csv": "4384115e6fd65ed65152df1ed48e278755c37fbf397bbef9b6908c5e566a78fa",
    "salt_cove_fractures_vertical.csv": "898b674440dee94de63e99ce49a51f1df0f1f84f25c1df46c48031705ab1710a",
}
DOWNLOAD_TIMEOUT = 30.0  # seconds


class DataError(InputError, RuntimeError):
    """A data file can be neither found nor downloaded, or its checksum is wrong.

    An input error (the data must be supplied); also a ``RuntimeError``, as before
    :mod:`refstate_dfm.errors` existed."""


def sha256_of(path: Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 16), b""):
            h.update(chunk)
    return h.hexdigest()


def cache_dir() -> Path:
    """The user cache directory for downloaded data (not created)."""
    if os.environ.get(ENV_CACHE):
        return Path(os.environ[ENV_CACHE]).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "refstate_dfm"


def download_bytes(url: str, timeout: float = DOWNLOAD_TIMEOUT) -> bytes:
    """Fetch ``url``; raises :class:`OSError` (incl. ``urllib.error.URLError``) on failure."""
    req = urllib.request.Request(url, headers={"User-Agent": "refstate-dfm"})
    with urllib.request.urlopen(req, timeout=timeout) as resp:  # noqa: S310 (fixed https URL)
        return resp.read()


def _checked(path: Path, name: str, origin: str) -> Path:
    digest = sha256_of(path)
    if digest != SHA256[name]:
        raise DataError(f"{path} (from {origin}) does not match the pinned sha256 of {name} "
                        f"(expected {SHA256[name]}, got {digest}); replace it with the original "
                        f"file from {BASE_URL}{name}")
    return path


def _fetch_into_cache(name: str) -> Path:
    url = BASE_URL + name
    hint = (f"set {ENV_DATA} to a directory holding {name}, or pass path=...; "
            f"the file is {url}")
    try:
        payload = download_bytes(url)
    except (OSError, ValueError) as e:  # URLError, timeouts, HTTP errors are OSErrors
        raise DataError(f"could not download {url} ({e}); {hint}") from None
    digest = hashlib.sha256(payload).hexdigest()
    if digest != SHA256[name]:
        raise DataError(f"download of {url} has sha256 {digest}, expected {SHA256[name]}; "
                        f"not cached; {hint}")
    target_dir = cache_dir()
    try:
        target_dir.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".part", dir=target_dir)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(payload)
            os.replace(tmp, target_dir / name)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as e:
        raise DataError(f"could not write {name} into the cache {target_dir} ({e}); "
                        f"set {ENV_CACHE} to a writable directory or {ENV_DATA} to the data") from None
    return target_dir / name


def salt_cove(vertical: bool = True, path: str | os.PathLike[str] | None = None) -> Path:
    """Path to the Salt Cove network CSV (``vertical``: the variant with vertical orientation used
    in the paper's Section 4). See the module docstring for the search order."""
    name = "salt_cove_fractures_vertical.csv" if vertical else "salt_cove_fractures.csv"
    if path is not None:
        p = Path(path).expanduser()
        candidate = p / name if p.is_dir() else p
        if not candidate.is_file():
            raise DataError(f"{candidate} not found (explicit path for {name})")
        return _checked(candidate.resolve(), name, "the explicit path")
    env = os.environ.get(ENV_DATA)
    if env:
        candidate = Path(env).expanduser() / name
        if candidate.is_file():
            return _checked(candidate.resolve(), name, f"${ENV_DATA}")
    cached = cache_dir() / name
    if cached.is_file():
        if sha256_of(cached) == SHA256[name]:
            return cached
        cached.unlink(missing_ok=True)  # corrupted cache entry: fetch again
    return _fetch_into_cache(name)


def find_scene(name: str, near: str | os.PathLike[str] | None = None) -> Path:
    """The scene file ``name`` of the examples: in ``near/scenes`` (a script's own folder), then in
    ``scenes/`` and ``examples/scenes/`` below the working directory (Jupyter runs a notebook in
    its own folder), then among the scenes shipped with the package (``refstate_dfm/scenes/``).
    FileNotFoundError naming every place looked at."""
    import importlib.resources

    looked = [Path(near) / "scenes" / name] if near is not None else []
    looked += [Path.cwd() / "scenes" / name, Path.cwd() / "examples" / "scenes" / name]
    for path in looked:
        if path.is_file():
            return path
    packaged = importlib.resources.files("refstate_dfm").joinpath("scenes").joinpath(name)
    if packaged.is_file():
        return Path(str(packaged))
    places = ", ".join(str(p) for p in looked)
    raise FileNotFoundError(f"scene {name!r} not found; looked in {places} and in the package "
                            f"(refstate_dfm/scenes/{name}). Run the notebook from examples/ or set "
                            "the working directory to the repository root.")


#: where :func:`synthetic_network` places its segments (xmin, ymin, xmax, ymax), m
SYNTHETIC_REGION = (450.0, -3550.0, 550.0, -3450.0)


def synthetic_network(seed: int = 68, n: int = 5) -> np.ndarray:
    """A small deterministic stand-in for the Salt Cove network, ``(n, 4)`` segments.

    ``n`` straight segments 50-90 m long with random orientations and centres near (500, -3500),
    drawn from a fixed seed; with the defaults they all lie in :data:`SYNTHETIC_REGION`, cross
    each other 8 times at angles above 25 degrees, and no crossing or tip is closer than 6 m to
    another (so a 2 m mesh resolves them).
    """
    rng = np.random.default_rng(seed)
    centres = rng.uniform([485.0, -3515.0], [515.0, -3485.0], size=(n, 2))
    lengths = rng.uniform(50.0, 90.0, size=n)
    angles = rng.uniform(0.0, np.pi, size=n)
    half = 0.5 * lengths[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])
    x0, y0, x1, y1 = SYNTHETIC_REGION
    ends = np.hstack([centres - half, centres + half])
    return np.clip(ends, [x0, y0, x0, y0], [x1, y1, x1, y1])


def synthetic_salt_cove_tables() -> dict:
    """The packaged Salt Cove scene (``scenes/salt_cove.toml``) as TOML tables, with the
    embedded :func:`synthetic_network` in place of the outcrop's network file: the demo's rock,
    fluid, loads, boundaries and initializer on a network that needs no data."""
    import importlib.resources
    import tomllib

    text = importlib.resources.files("refstate_dfm").joinpath("scenes/salt_cove.toml").read_text(encoding="utf-8")
    raw = tomllib.loads(text)
    fractures = {k: v for k, v in raw.get("fractures", {}).items() if k not in ("file", "segments")}
    raw["fractures"] = {**fractures, "segments": synthetic_network().tolist()}
    return raw
