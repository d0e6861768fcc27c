"""Suite-wide pytest hooks: a skipped test fails the run unless it is marked as needing an
optional stack (issue 9, section 3), so a missing test dependency cannot pass silently.

Tests marked ``maniskill`` or ``mjx`` may skip where mani-skill/Vulkan or jax/brax/mujoco are
not installed; any other skip (an ``importorskip`` of a ``test`` extra, a missing data file) is
reported and makes pytest exit with status 1.
"""

from __future__ import annotations

from collections.abc import Generator

import pytest

ALLOWED_SKIP_MARKERS = ("maniskill", "mjx")

_unexpected: list[str] = []


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Generator[None, None, None]:
    outcome = yield
    report = outcome.get_result()
    if report.skipped and not any(item.get_closest_marker(m) for m in ALLOWED_SKIP_MARKERS):
        reason = report.longrepr[-1] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        _unexpected.append(f"{item.nodeid}: {reason}")


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if _unexpected:
        terminalreporter.section("unexpected skips (only maniskill/mjx tests may skip)", red=True)
        for line in _unexpected:
            terminalreporter.line(line)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if _unexpected and exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
