"""The picture tests' switch: ``--regenerate-pictures`` rewrites the references.

Without the option (every ``make test``) a missing or different reference is
a failure; only ``make pictures`` passes the option. The option exists when
``tests/pictures`` is named on the command line, so ``pytest tests
--regenerate-pictures`` is refused rather than silently regenerating.
"""

from __future__ import annotations

import pytest

WRITTEN = pytest.StashKey[list[str]]()


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--regenerate-pictures",
        action="store_true",
        default=False,
        help="rewrite tests/pictures/*.png from this checkout's renders (make pictures)",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.stash[WRITTEN] = []


@pytest.fixture(scope="session")
def regenerate_pictures(pytestconfig: pytest.Config) -> bool:
    """True under ``--regenerate-pictures``: write the references instead of comparing."""
    return bool(pytestconfig.getoption("--regenerate-pictures", default=False))


@pytest.fixture(scope="session")
def written_pictures(pytestconfig: pytest.Config) -> list[str]:
    """Names of the references this run rewrote (listed in the terminal summary)."""
    return pytestconfig.stash[WRITTEN]


def pytest_terminal_summary(terminalreporter, exitstatus: int, config: pytest.Config) -> None:
    if not config.getoption("--regenerate-pictures", default=False):
        return
    written = config.stash.get(WRITTEN, [])
    if written:
        terminalreporter.write_line(f"picture references rewritten: {', '.join(sorted(written))}")
        terminalreporter.write_line(
            "look at them (git diff --stat tests/pictures) before committing"
        )
    else:
        terminalreporter.write_line("picture references: every render equals its reference")
