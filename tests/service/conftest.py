"""The service tests' shared service.

``p2_service``: ``serve builtin:phantom@24 --brick 16 --interactive-fps 15`` on
two workers, started once for the folder and used by the modules that only
talk to it (the fuzz, the slow and bursty clients, drafts and stills). Those
modules neither stop nor break it, and each sets the whole style and view it
needs first, so what one module leaves behind does not reach the next.
Modules that kill, stop or restart a service start their own.
"""

from __future__ import annotations

import pytest

from testkit.services import running

#: Longer than the folder's run: the service lives from its first user to the last.
SHARED_DEADLINE_S = 1800.0


@pytest.fixture(scope="package")
def p2_service(npr_cache):
    extra = ["--interactive-fps", "15"]
    with running(2, "builtin:phantom@24", 16, extra=extra, deadline_s=SHARED_DEADLINE_S) as svc:
        yield svc
