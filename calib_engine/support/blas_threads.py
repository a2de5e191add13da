"""One BLAS thread for the processes AccelCal starts, unless the user chose a number.

numpy's bundled OpenBLAS starts a thread per core when numpy is imported. Every matrix this
project multiplies is at most 9 columns wide, where those threads only cost: measured on a
2-core machine, their start-up is about 0.07-0.1 s of CPU (a third of a whole ``accelcal
calibrate`` run on imu_tk's xsens file), and a (3.6 M x 3) @ (3 x 3) product takes 0.48 s with
them against 0.08 s without. The limit is set through the environment, the only way OpenBLAS
reads it, so it must happen before numpy is first imported; an entry point calls
``use_one_blas_thread`` first thing. A value the user set (OPENBLAS_NUM_THREADS=4 ...) is kept.
"""

from __future__ import annotations

import os
import sys

# OpenBLAS (numpy's wheels; its OpenMP builds read this one first too), and MKL for builds
# against it. Not OMP_NUM_THREADS: other libraries' own thread pools (pyarrow's) follow that.
BLAS_THREAD_VARIABLES: tuple[str, ...] = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
SET_HERE: list[str] = []  # the variables use_one_blas_thread set in this process (not the user's)


def use_one_blas_thread() -> list[str]:
    """Set each BLAS thread variable the environment does not have to 1; returns those set.

    Does nothing once numpy is imported (its BLAS has read the environment already).
    """
    if "numpy" in sys.modules:
        return []
    chosen = [name for name in BLAS_THREAD_VARIABLES if name not in os.environ]
    for name in chosen:
        os.environ[name] = "1"
    SET_HERE.extend(chosen)
    return chosen


def user_environment() -> dict[str, str]:
    """This process's environment without the limits ``use_one_blas_thread`` set here: what a
    benchmark's child should start from, so it measures as the user's own process would."""
    return {k: v for k, v in os.environ.items() if k not in SET_HERE}
