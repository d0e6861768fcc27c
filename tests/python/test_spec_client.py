"""The VLM client and both stages end to end against a scripted chat-completions server.

The server runs on 127.0.0.1 in a thread of the test process and answers each POST to
``/chat/completions`` with the next scripted reply (status, body, headers, delay).
"""

from __future__ import annotations

import copy
import http.server
import json
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import av
import numpy as np
import pytest

from video2stl.cli import main as cli_main
from video2stl.spec.bank_models import ManipulationBank
from video2stl.spec.cache import OfflineCacheMiss, ResponseCache
from video2stl.spec.client import ChatClient, ClientConfig, ClientError, reply_text
from video2stl.spec.stages import StageError, VlmSession, run_stage1, run_stage2
from video2stl.spec.trace_models import ManipulationTrace
from video2stl.spec.video import FrameSampling

TRACE: dict[str, Any] = {
    "manipulation_context": {"confidence": 0.9, "evidence": "a hand places a ball in a bowl"},
    "entity_mapping": {
        "effector": "hand",
        "object": "ball",
        "receptacle": "bowl",
        "handle": None,
        "articulated_part": None,
        "goal": None,
        "support": "table",
    },
    "visibility": {
        "effector": "clear",
        "object": "clear",
        "receptacle": "clear",
        "handle": "n/a",
        "articulated_part": "n/a",
        "goal": "n/a",
        "support": "clear",
    },
    "observed_events": [
        {
            "event_id": "e1",
            "state_or_event": "Grasped(object)",
            "event_class": "essential_candidate",
            "confidence": 0.9,
            "visual_evidence": "fingers close on the ball",
        },
        {
            "event_id": "e2",
            "state_or_event": "In_receptacle(object,receptacle)",
            "event_class": "terminal_candidate",
            "confidence": 0.9,
            "visual_evidence": "the ball rests in the bowl",
        },
    ],
    "temporal_relations": [{"event_1": "e1", "relation": "before", "event_2": "e2", "confidence": 0.9}],
    "persistent_properties": [],
    "missing_concepts": [],
    "uncertainties": [],
}


def _candidate(candidate_id: str, formula: str, predicates: list[str], symbols: list[str]) -> dict[str, Any]:
    return {
        "candidate_id": candidate_id,
        "description": "grasp, then the ball ends in the bowl",
        "formula": formula,
        "predicates_used": predicates,
        "supporting_event_ids": ["e1", "e2"],
        "excluded_incidental_event_ids": [],
        "ordered_events": predicates,
        "persistent_requirements": [],
        "symbolic_parameters": symbols,
        "semantic_complexity": "moderate",
        "rationale": "e1 before e2",
    }


GOOD = _candidate(
    "phi_1",
    "F_[0,H_task](Grasped(object) AND F_[0,h_place](In_receptacle(object,receptacle)))",
    ["Grasped(object)", "In_receptacle(object,receptacle)"],
    ["H_task", "h_place"],
)
DISJUNCTIVE = _candidate(
    "phi_2",
    "F_[0,H_task](Grasped(object)) OR F_[0,H_task](In_receptacle(object,receptacle))",
    ["Grasped(object)", "In_receptacle(object,receptacle)"],
    ["H_task"],
)


def _bank(*candidates: dict[str, Any]) -> dict[str, Any]:
    return {
        "ontology_sufficiency": "sufficient",
        "ontology_note": "grasp and containment are in the ontology",
        "candidate_specifications": copy.deepcopy(list(candidates)),
        "stage1_ambiguities_affecting_specification": [],
    }


@dataclass
class Reply:
    """One scripted answer: HTTP status, body (a dict is wrapped as a chat completion)."""

    content: str | None = None
    status: int = 200
    body: str | None = None
    headers: dict[str, str] = field(default_factory=dict)
    delay_s: float = 0.0

    def payload(self) -> bytes:
        if self.body is not None:
            return self.body.encode()
        completion = {
            "id": "chatcmpl-test",
            "object": "chat.completion",
            "choices": [
                {
                    "index": 0,
                    "message": {"role": "assistant", "content": self.content},
                    "finish_reason": "stop",
                }
            ],
        }
        return json.dumps(completion).encode()


class ScriptedServer:
    def __init__(self) -> None:
        self.script: list[Reply] = []
        self.requests: list[dict[str, Any]] = []
        self.headers: list[dict[str, str]] = []
        self._lock = threading.Lock()
        owner = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_POST(self) -> None:
                length = int(self.headers.get("Content-Length", "0"))
                body = json.loads(self.rfile.read(length))
                with owner._lock:
                    owner.requests.append(body)
                    owner.headers.append(dict(self.headers))
                    reply = owner.script.pop(0) if owner.script else Reply(status=500, body="{}")
                if self.path != "/v1/chat/completions":
                    reply = Reply(status=404, body='{"error": "wrong path"}')
                threading.Event().wait(reply.delay_s)
                data = reply.payload()
                try:
                    self.send_response(reply.status)
                    for name, value in reply.headers.items():
                        self.send_header(name, value)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass

            def log_message(self, format: str, *args: Any) -> None:
                return

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    @property
    def base_url(self) -> str:
        host, port = self.httpd.server_address[:2]
        return f"http://{host!s}:{port}/v1"

    def push(self, *replies: Reply) -> None:
        self.script.extend(replies)


@pytest.fixture
def server() -> Iterator[ScriptedServer]:
    scripted = ScriptedServer()
    scripted.thread.start()
    try:
        yield scripted
    finally:
        scripted.httpd.shutdown()
        scripted.httpd.server_close()
        scripted.thread.join()


def _session(server: ScriptedServer, tmp_path: Path, **overrides: Any) -> tuple[VlmSession, list[float]]:
    sleeps: list[float] = []
    settings: dict[str, Any] = {"timeout_s": 5.0, "max_retries": 2, "backoff_s": 0.01}
    settings.update(overrides)
    config = ClientConfig(base_url=server.base_url, model="test-vlm", api_key="sk-test", **settings)
    client = ChatClient(config, sleep=sleeps.append)
    return VlmSession(config, ResponseCache(tmp_path / "cache"), client), sleeps


def _trace() -> ManipulationTrace:
    return ManipulationTrace.model_validate(TRACE)


def test_valid_reply_is_cached_and_replays_offline(server: ScriptedServer, tmp_path: Path) -> None:
    server.push(Reply(json.dumps(_bank(GOOD))))
    session, _ = _session(server, tmp_path)
    result = run_stage2(_trace(), session)
    assert result.attempts == 1
    assert isinstance(result.value.bank, ManipulationBank)
    assert [v.status for v in result.value.report.verdicts] == ["ok"]
    (request,) = server.requests
    assert request["model"] == "test-vlm" and request["temperature"] == 0.0
    assert request["response_format"] == {"type": "json_object"}
    assert [m["role"] for m in request["messages"]] == ["system", "user"]
    assert '"Grasped(object)"' in request["messages"][1]["content"]
    assert server.headers[0]["Authorization"] == "Bearer sk-test"
    assert session.cache.path(result.cache_keys[0]).is_file()

    offline = VlmSession(session.config, ResponseCache(tmp_path / "cache", offline=True))
    replay = run_stage2(_trace(), offline)
    assert replay.value.bank == result.value.bank and len(server.requests) == 1


def test_offline_miss_never_calls_the_server(server: ScriptedServer, tmp_path: Path) -> None:
    session, _ = _session(server, tmp_path)
    offline = VlmSession(session.config, ResponseCache(tmp_path / "empty", offline=True))
    with pytest.raises(OfflineCacheMiss, match="offline: no cached response"):
        run_stage2(_trace(), offline)
    assert server.requests == []


def test_invalid_json_is_reasked_once_then_fails(server: ScriptedServer, tmp_path: Path) -> None:
    server.push(Reply("Sure! Here is the bank: {"), Reply("```json\n{}\n```"))
    session, _ = _session(server, tmp_path)
    with pytest.raises(StageError) as raised:
        run_stage2(_trace(), session)
    error = raised.value
    assert error.stage == "stage2" and len(error.errors) == 2
    assert "the reply is not valid JSON: Expecting value at line 1 column 1 (char 0)" in error.errors[0]
    assert "attempt 2:" in str(error)
    assert len(server.requests) == 2
    second = server.requests[1]["messages"]
    assert [m["role"] for m in second] == ["system", "user", "assistant", "user"]
    assert second[2]["content"] == "Sure! Here is the bank: {"
    assert "not valid JSON" in second[3]["content"]


def test_schema_violation_then_valid_retry(server: ScriptedServer, tmp_path: Path) -> None:
    broken = _bank(GOOD)
    broken["ontology_sufficiency"] = "mostly"
    broken["candidate_specifications"][0]["semantic_complexity"] = 3
    server.push(Reply(json.dumps(broken)), Reply(json.dumps(_bank(GOOD))))
    session, _ = _session(server, tmp_path)
    result = run_stage2(_trace(), session)
    assert result.attempts == 2 and len(result.cache_keys) == 2
    reask = server.requests[1]["messages"][3]["content"]
    assert "ontology_sufficiency: Input should be" in reask
    assert "candidate_specifications.0.semantic_complexity" in reask


def test_rejected_candidates_are_kept_unless_strict(server: ScriptedServer, tmp_path: Path) -> None:
    server.push(Reply(json.dumps(_bank(GOOD, DISJUNCTIVE))))
    session, _ = _session(server, tmp_path)
    kept = run_stage2(_trace(), session)
    assert [v.status for v in kept.value.report.verdicts] == ["ok", "rejected"]
    assert kept.value.report.verdict("phi_2").rules == ("disjunction",)

    server.push(Reply(json.dumps(_bank(GOOD, DISJUNCTIVE))), Reply(json.dumps(_bank(GOOD))))
    strict_session, _ = _session(server, tmp_path / "strict")
    strict = run_stage2(_trace(), strict_session, reject_candidates=True)
    assert strict.attempts == 2 and len(strict.value.bank.candidate_specifications) == 1
    assert "phi_2: disjunction" in server.requests[-1]["messages"][3]["content"]


def test_reply_may_not_claim_implementation_origin(server: ScriptedServer, tmp_path: Path) -> None:
    claimed = _bank(dict(GOOD, origin="implementation_supplied"))
    server.push(Reply(json.dumps(claimed)), Reply(json.dumps(claimed)))
    session, _ = _session(server, tmp_path)
    with pytest.raises(StageError, match="candidate_specifications.0.origin"):
        run_stage2(_trace(), session)


def test_timeout_is_retried(server: ScriptedServer, tmp_path: Path) -> None:
    server.push(Reply(json.dumps(_bank(GOOD)), delay_s=1.0), Reply(json.dumps(_bank(GOOD))))
    session, sleeps = _session(server, tmp_path, timeout_s=0.2)
    result = run_stage2(_trace(), session)
    assert result.attempts == 1 and len(server.requests) == 2
    assert sleeps == [0.01]


def test_timeout_without_retries_fails(server: ScriptedServer, tmp_path: Path) -> None:
    server.push(Reply(json.dumps(_bank(GOOD)), delay_s=1.0))
    session, _ = _session(server, tmp_path, timeout_s=0.2, max_retries=0)
    with pytest.raises(ClientError, match="no reply after 1 attempts: timed out after 0.2 s"):
        run_stage2(_trace(), session)


def test_http_429_then_success(server: ScriptedServer, tmp_path: Path) -> None:
    server.push(
        Reply(status=429, body='{"error": "slow down"}', headers={"Retry-After": "0"}),
        Reply(status=503, body='{"error": "busy"}'),
        Reply(json.dumps(_bank(GOOD))),
    )
    session, sleeps = _session(server, tmp_path)
    result = run_stage2(_trace(), session)
    assert result.attempts == 1 and len(server.requests) == 3
    assert sleeps == [0.0, 0.02]


def test_persistent_server_errors_exhaust_the_retries(server: ScriptedServer, tmp_path: Path) -> None:
    server.push(*[Reply(status=502, body='{"error": "gateway"}') for _ in range(3)])
    session, sleeps = _session(server, tmp_path)
    with pytest.raises(ClientError, match="no reply after 3 attempts: HTTP 502"):
        run_stage2(_trace(), session)
    assert sleeps == [0.01, 0.02]


def test_client_errors_are_not_retried(server: ScriptedServer, tmp_path: Path) -> None:
    server.push(Reply(status=401, body='{"error": "bad key"}'))
    session, sleeps = _session(server, tmp_path)
    with pytest.raises(ClientError, match='HTTP 401: {"error": "bad key"}'):
        run_stage2(_trace(), session)
    assert sleeps == [] and len(server.requests) == 1


def test_reply_text_requires_content() -> None:
    assert reply_text({"choices": [{"message": {"content": [{"type": "text", "text": "{}"}]}}]}) == "{}"
    with pytest.raises(ClientError, match="no choices"):
        reply_text({"error": "x"})
    with pytest.raises(ClientError, match="finish_reason 'length'"):
        reply_text({"choices": [{"message": {"content": None}, "finish_reason": "length"}]})


def test_config_from_environment() -> None:
    env = {
        "VIDEO2STL_BASE_URL": "http://127.0.0.1:9/v1",
        "VIDEO2STL_MODEL": "local-vlm",
        "OPENAI_API_KEY": "sk-openai",
    }
    config = ClientConfig.from_env(env)
    assert (config.base_url, config.model, config.api_key) == (
        "http://127.0.0.1:9/v1",
        "local-vlm",
        "sk-openai",
    )
    assert ClientConfig.from_env({**env, "VIDEO2STL_API_KEY": "sk-own"}).api_key == "sk-own"
    assert ClientConfig.from_env(env, model="other", timeout_s=3.0).model == "other"
    assert ClientConfig.from_env({"VIDEO2STL_MODEL": "m"}).base_url == "https://api.openai.com/v1"
    with pytest.raises(ValueError, match="VIDEO2STL_MODEL"):
        ClientConfig.from_env({})
    with pytest.raises(ValueError, match="http:// or https://"):
        ClientConfig(base_url="127.0.0.1:8000", model="m")


@pytest.fixture(scope="module")
def video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("clip") / "demo.mp4"
    with av.open(str(path), "w") as container:
        stream = container.add_stream("libx264", rate=8)
        stream.width, stream.height, stream.pix_fmt = 64, 48, "yuv420p"
        for index in range(16):
            frame = np.full((48, 64, 3), index * 15, dtype=np.uint8)
            for packet in stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def test_stage1_end_to_end_with_frames(server: ScriptedServer, tmp_path: Path, video: Path) -> None:
    wrong = copy.deepcopy(TRACE)
    wrong["observed_events"][0]["state_or_event"] = "Grab(object)"
    server.push(Reply(json.dumps(wrong)), Reply(json.dumps(TRACE)))
    session, _ = _session(server, tmp_path)
    result = run_stage1(video, "manipulation", session, FrameSampling(num_frames=4, max_side=32))
    assert result.attempts == 2
    assert result.value == ManipulationTrace.model_validate(TRACE)
    content = server.requests[0]["messages"][1]["content"]
    images = [part for part in content if part["type"] == "image_url"]
    assert len(images) == 4
    assert all(part["image_url"]["url"].startswith("data:image/jpeg;base64,") for part in images)
    assert content[1]["text"] == "Frame 1 at t = 0.00 s:"
    assert "unknown_predicate" in server.requests[1]["messages"][3]["content"]
    stored = json.loads(session.cache.path(result.cache_keys[0]).read_text())
    assert stored["request"]["messages"][1]["content"][2]["image_url"]["url"].startswith("<data url")

    offline = VlmSession(session.config, ResponseCache(tmp_path / "cache", offline=True))
    sampling = FrameSampling(num_frames=4, max_side=32)
    assert run_stage1(video, "manipulation", offline, sampling).value == result.value
    edited = tmp_path / "edited.mp4"
    edited.write_bytes(video.read_bytes() + b"\0")
    with pytest.raises(OfflineCacheMiss):
        run_stage1(edited, "manipulation", offline, sampling)
    with pytest.raises(OfflineCacheMiss):
        run_stage1(video, "manipulation", offline, FrameSampling(num_frames=5, max_side=32))


def test_cli_trace_and_bank(
    server: ScriptedServer, tmp_path: Path, video: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    server.push(Reply(json.dumps(TRACE)), Reply(json.dumps(_bank(GOOD, DISJUNCTIVE))))
    common = ["--base-url", server.base_url, "--model", "test-vlm", "--cache-dir", str(tmp_path / "c")]
    trace_file, bank_file = tmp_path / "trace.json", tmp_path / "bank.json"
    argv = ["trace", str(video), "--domain", "manipulation", "--frames", "3", *common]
    assert cli_main([*argv, "-o", str(trace_file)]) == 0
    assert json.loads(trace_file.read_text()) == ManipulationTrace.model_validate(TRACE).model_dump(
        mode="json"
    )
    assert cli_main(["bank", str(trace_file), *common, "-o", str(bank_file)]) == 0
    written = json.loads(bank_file.read_text())
    assert [c["candidate_id"] for c in written["candidate_specifications"]] == ["phi_1", "phi_2"]
    assert "origin" not in written["candidate_specifications"][0]
    assert "phi_2: rejected: disjunction" in capsys.readouterr().err

    assert cli_main(["bank", str(trace_file), *common, "--offline", "-o", str(bank_file)]) == 0
    assert (
        cli_main(["trace", str(video), "--domain", "manipulation", "--frames", "2", *common, "--offline"])
        == 1
    )
    assert "offline: no cached response" in capsys.readouterr().err
    assert len(server.requests) == 2
    assert cli_main(["bank", str(tmp_path / "nothing.json"), *common]) == 2
