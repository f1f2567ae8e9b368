"""The cases of tests/node/test_node_clip.py, run with the CPU backend (testkit/stand_in.py)."""

import test_node_clip

from testkit.stand_in import adopt

pytestmark = test_node_clip.pytestmark if hasattr(test_node_clip, "pytestmark") else []
adopt(globals(), test_node_clip)
