"""Fixtures shared by several test files: a scenario that loads and runs in about a second, and
results computed once per session for every worker."""

import hashlib
import os
import pickle
from pathlib import Path

#: 4 s, two reference periods of 2 s, a 30-row window, two warm-start generations.
TINY = {
    "duration": 4.0,
    "reference": {"period": 2.0},
    "identifier": {"window": 30, "warm_generations": 2},
    "excitation": {"duration": 5.0},
}
#: :data:`TINY` as a scenario file.
TINY_TOML = """\
duration = 4.0
[reference]
period = 2.0
[identifier]
window = 30
warm_generations = 2
[excitation]
duration = 5.0
"""


def computed_once(folder, key: bytes, compute):
    """``compute()``, once per test session for ``key`` (any bytes naming what it depends on),
    shared through a pickle file in ``folder`` by every pytest-xdist worker of the session:
    the first caller computes it under a lock while the others wait, then read the file. Every
    caller gets its own copy through a pickle round trip, which keeps every bit of the arrays.
    Without POSIX file locks (Windows) two workers may both compute it; the file is replaced
    whole, so either copy is read."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover
        fcntl = None
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / (hashlib.sha256(key).hexdigest()[:32] + ".pkl")
    with open(path.with_suffix(".lock"), "w") as lock:
        if fcntl is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)
        if path.exists():
            return pickle.loads(path.read_bytes())
        data = pickle.dumps(compute())
        part = path.with_suffix(f".{os.getpid()}.part")
        part.write_bytes(data)
        part.replace(path)
        return pickle.loads(data)


def session_folder(tmp_path_factory) -> Path:
    """A folder of this test session shared by its pytest-xdist workers (each worker's base
    temporary folder is in the session's own one), for :func:`computed_once`."""
    base = tmp_path_factory.getbasetemp()
    return (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "computed-once"
