"""How many threads a node's numerical libraries use.

torch (and OpenCV) start one worker per core. On a 2-core robot computer the nodes of the graph
share the cores, and torch's workers spin-wait between operations: with 2 threads the policy
node spent 60 ms of CPU per step for a 31 ms step, with 1 thread 34 ms for 34 ms (the demo's
local graphs replayed in-process). ``compute_threads`` (a parameter of the nodes that run
networks) is 1 by default for that reason.
"""
from __future__ import annotations

import sys


def limit_compute_threads(threads: int) -> None:
    """torch's intra-op pool and OpenCV's pool, of those this process has imported, to ``threads`` (0: leave
    the libraries' default). Call it once the node's modules are imported (in its constructor)."""
    if threads <= 0:
        return
    if (torch := sys.modules.get('torch')) is not None:
        torch.set_num_threads(threads)
    if (cv2 := sys.modules.get('cv2')) is not None:
        cv2.setNumThreads(threads)
