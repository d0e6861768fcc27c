"""Suite-wide pytest hooks: a skipped test fails the run unless it is marked as needing an
optional stack (issue 9, section 3), so a missing test dependency cannot pass silently. Also the
``load_script`` fixture, which imports one of ``scripts/*.py`` as a module.

Tests marked ``maniskill`` or ``mjx`` may skip where mani-skill/Vulkan or jax/brax/mujoco are
not installed; any other skip (an ``importorskip`` of a ``test`` extra, a missing data file) is
reported and makes pytest exit with status 1.
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Callable, Generator
from pathlib import Path
from types import ModuleType

import pytest

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"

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


@pytest.fixture(scope="session")
def load_script() -> Callable[[str], ModuleType]:
    """``load_script(name)`` imports ``scripts/<name>.py`` once and returns the module."""
    def load(name: str) -> ModuleType:
        if name in sys.modules:
            return sys.modules[name]
        spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up while being built
        spec.loader.exec_module(module)
        return module
    return load
