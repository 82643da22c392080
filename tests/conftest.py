"""Settings of every test process.

One intra-op thread per process: the tests run on one pytest-xdist worker per core (the
README's command), and torch's default, one thread per core in each worker,
oversubscribes the cores; the small batched products of a rollout then wait on each
other's threads. Measured on two cores (tests/test_hints_loop.py and
tests/test_loop_state.py, ``-n auto``): 39 s with one thread per worker, 83 s with the
default.
"""

import torch

torch.set_num_threads(1)
