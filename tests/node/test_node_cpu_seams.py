"""The cases of tests/node/test_node_seams.py, run with the CPU backend (testkit/stand_in.py)."""

import test_node_seams

from testkit.stand_in import adopt

pytestmark = test_node_seams.pytestmark if hasattr(test_node_seams, "pytestmark") else []
adopt(globals(), test_node_seams)
