"""tests/test_node_seams.py's renderer cases, run with the CPU backend (see cpu_stand_in.py)."""

import test_node_seams
from cpu_stand_in import adopt

pytestmark = test_node_seams.pytestmark if hasattr(test_node_seams, "pytestmark") else []
adopt(globals(), test_node_seams)
