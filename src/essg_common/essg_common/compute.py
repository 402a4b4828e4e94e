"""How many threads a node's numerical libraries use.

torch, OpenCV and numpy's OpenBLAS start one worker per core. On a 2-core robot computer the
nodes of the graph share the cores, and those workers spin-wait between operations: with 2
threads the policy node spent 60 ms of CPU per step for a 31 ms step, with 1 thread 34 ms for
34 ms (the demo's local graphs replayed in-process); the SGGen perception node 373 ms of CPU
per step for 187 ms, and 199 ms with one OpenBLAS thread (bench/bench_demo.py --detector
learned). ``compute_threads`` (a parameter of the nodes that run networks) is 1 by default for
that reason.
"""
from __future__ import annotations

import sys

try:
    from threadpoolctl import threadpool_limits
except ImportError:   # optional (requirements/ installs it): without it BLAS keeps one thread per core
    threadpool_limits = None


def limit_compute_threads(threads: int) -> None:
    """torch's intra-op pool, OpenCV's pool and the BLAS / OpenMP pools this process has loaded, to
    ``threads`` (0: leave the libraries' default). Call it once the node's modules are imported (in its
    constructor): a library loaded later keeps its default."""
    if threads <= 0:
        return
    if threadpool_limits is not None:
        threadpool_limits(limits=threads)   # stays in force (it is undone only by its restore method)
    if (torch := sys.modules.get('torch')) is not None:
        torch.set_num_threads(threads)
    if (cv2 := sys.modules.get('cv2')) is not None:
        cv2.setNumThreads(threads)
