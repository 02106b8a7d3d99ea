"""picking: learned bin picking on a Franka cell, simulated in Drake (see README.md)."""

import os as _os

# numpy's OpenBLAS starts a pool of busy-waiting threads, one per core, when numpy is imported. Each of our
# processes (an env worker, a collector, the learner beside them) wants one core, and on two cores the
# spinning pools made the wrist camera's back-projection (a 3 x 3 by 3 x 300,000 product) 5-10x slower
# whenever two processes ran (docs/learner.md, "Cheaper everything"). One BLAS thread per process unless the
# environment says otherwise; it applies where picking is imported before numpy, and child processes
# inherit it.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
