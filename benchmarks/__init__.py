"""Benchmarks that reproduce the paper's experiments (run as ``python -m benchmarks.table2``).

BLAS and OpenMP run single-threaded here unless the environment says otherwise: the
engine works on many small matrices, for which multi-threaded OpenBLAS is about 4x slower
on two cores. The variables are set here, in the package, because ``python -m
benchmarks.<module>`` imports the package before the module, so this runs before numpy
is first imported (numpy reads them only then).
"""

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
