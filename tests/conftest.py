"""Test-session settings.

Under pytest-xdist every worker runs on one core: each limits numba's and the BLAS libraries'
threads to one (before anything imports them), so two workers on two cores do not each start
two threads and fight over the cores. Results do not depend on it (the loop pins BLAS itself,
and the parallel kernels give the serial ones' numbers).
"""

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    for _name in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_name, "1")
