"""The compiled kernels of genfuzzy and the one switch that turns them off.

``HAVE_NUMBA`` is True when numba imports and the environment variable ``GENFUZZY_DISABLE_JIT``
is not ``"1"`` (read once, at import). Every compiled kernel of the package lives in a module of
this package named after the module it serves (:mod:`._jit.fuzzy`, :mod:`._jit.consequents`,
:mod:`._jit.genetic`, :mod:`._jit.plant`) and is compiled by :func:`njit`; without numba the
same functions stay plain Python (and numba is never imported), and every public function takes
its NumPy path, which gives the same numbers to rounding.
"""

from __future__ import annotations

import os

__all__ = ["HAVE_NUMBA", "njit", "prange"]

try:  # pragma: no cover - exercised by the import itself
    if os.environ.get("GENFUZZY_DISABLE_JIT") == "1":
        raise ImportError
    import numba

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    numba = None
    HAVE_NUMBA = False


def njit(*args, **options):
    """``numba.njit(cache=True, fastmath=False, **options)``, or the function itself without numba.

    Use as ``@njit`` or ``@njit(inline="always")``. ``fastmath=False`` keeps the floating-point
    operations in the order written (no contraction, no reassociation), which the kernels rely on
    to match their NumPy references bit for bit; a kernel that accepts one rounding less passes
    ``fastmath={"contract"}`` itself.
    """
    if len(args) == 1 and callable(args[0]) and not options:
        return njit()(args[0])
    if not HAVE_NUMBA:
        return lambda f: f
    return numba.njit(*args, **({"cache": True, "fastmath": False} | options))


#: ``numba.prange`` (a parallel loop in a kernel compiled with ``parallel=True``), else ``range``.
prange = numba.prange if HAVE_NUMBA else range
