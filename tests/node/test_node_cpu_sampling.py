"""The cases of tests/node/test_node_sampling.py, run with the CPU backend (testkit/stand_in.py)."""

import test_node_sampling

from testkit.stand_in import adopt

pytestmark = test_node_sampling.pytestmark if hasattr(test_node_sampling, "pytestmark") else []
adopt(globals(), test_node_sampling)
