"""The CPU vector env's worker loop when its parent goes away (no simulator needed).

The worker process of :class:`video2stl.maniskill.vector_env.CpuVectorEnv` answers commands over a
pipe. Its envs are replaced here by a recorder, so the loop's own handling is what is tested: a
parent that closes the pipe while the worker waits, or while it computes an answer, must make the
worker return without closing its envs one by one (with thousands of envs that kept an orphaned
worker busy for minutes); a ``close`` command still closes them.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
from collections.abc import Iterator
from multiprocessing.connection import Connection
from typing import Any

import pytest

from video2stl.maniskill import vector_env
from video2stl.maniskill.vector_env import EnvConfig


class RecordingEnvs:
    """Stands in for the worker's envs: records ``close`` and can hold a step until released."""

    instances: list[RecordingEnvs] = []

    def __init__(self, config: EnvConfig, env_indices: list[int]) -> None:
        self.closed = False
        self.step_started = threading.Event()
        self.release_step = threading.Event()
        RecordingEnvs.instances.append(self)

    def spaces(self) -> str:
        return "spaces"

    def step(self, payload: Any) -> str:
        self.step_started.set()
        self.release_step.wait(timeout=10)
        return "stepped"

    def close(self) -> None:
        self.closed = True


@pytest.fixture
def worker(monkeypatch: pytest.MonkeyPatch) -> Iterator[tuple[Connection, threading.Thread]]:
    """A worker loop in a thread, its envs recorded; yields the parent's end and the thread."""
    RecordingEnvs.instances = []
    monkeypatch.setattr(vector_env, "_WorkerEnvs", RecordingEnvs)
    parent, child = mp.Pipe()
    config = EnvConfig(env_id="PushCube-v1", max_episode_steps=50, ignore_terminations=False)
    thread = threading.Thread(target=vector_env._worker_main, args=(child, config, [0]),
                              daemon=True)
    thread.start()
    assert parent.recv() == ("ok", "spaces")
    yield parent, thread
    thread.join(timeout=10)


def test_worker_returns_without_closing_envs_when_the_parent_closes_the_pipe(
        worker: tuple[Connection, threading.Thread]) -> None:
    parent, thread = worker
    parent.close()
    thread.join(timeout=10)
    assert not thread.is_alive()
    assert RecordingEnvs.instances[0].closed is False


def test_worker_returns_when_the_parent_is_gone_before_its_answer(
        worker: tuple[Connection, threading.Thread]) -> None:
    parent, thread = worker
    parent.send(("step", None))
    envs = RecordingEnvs.instances[0]
    assert envs.step_started.wait(timeout=10)
    parent.close()
    envs.release_step.set()
    thread.join(timeout=10)
    assert not thread.is_alive()
    assert envs.closed is False


def test_worker_closes_its_envs_on_the_close_command(
        worker: tuple[Connection, threading.Thread]) -> None:
    parent, thread = worker
    parent.send(("step", None))
    RecordingEnvs.instances[0].release_step.set()
    assert parent.recv() == ("ok", "stepped")
    parent.send(("close", None))
    thread.join(timeout=10)
    assert not thread.is_alive()
    assert RecordingEnvs.instances[0].closed is True
    parent.close()
