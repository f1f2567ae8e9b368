"""tests/test_node_sampling.py's renderer cases, run with the CPU backend (see cpu_stand_in.py)."""

import test_node_sampling
from cpu_stand_in import adopt

pytestmark = test_node_sampling.pytestmark if hasattr(test_node_sampling, "pytestmark") else []
adopt(globals(), test_node_sampling)
