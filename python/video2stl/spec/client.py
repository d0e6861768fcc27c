"""An OpenAI-compatible chat-completions client over ``urllib`` (paper Algorithm 1, lines 1–2).

It speaks ``POST {base_url}/chat/completions`` as hosted APIs and local servers (vLLM, Ollama,
llama.cpp) do. Configuration comes from the environment unless given:

``VIDEO2STL_BASE_URL`` (default ``https://api.openai.com/v1``), ``VIDEO2STL_MODEL``,
``VIDEO2STL_API_KEY`` or else ``OPENAI_API_KEY`` (optional: local servers need none).

HTTP 429, 5xx, timeouts and connection failures are retried, ``max_retries`` times, after an
exponential backoff of ``backoff_s * 2**attempt`` seconds (the server's ``Retry-After`` instead,
when it sends one), capped at ``max_backoff_s``; other HTTP errors fail at once with the status
and the server's message.
"""

from __future__ import annotations

import json
import os
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any, Literal

from video2stl.errors import Video2STLError

ResponseFormat = Literal["none", "json_object", "json_schema"]
DEFAULT_BASE_URL = "https://api.openai.com/v1"


class ClientError(Video2STLError, RuntimeError):
    """The chat-completions endpoint could not give a usable reply."""


@dataclass(frozen=True)
class ClientConfig:
    """Where and how to ask: endpoint, model, key, timeouts, retries and sampling settings."""

    base_url: str
    model: str
    api_key: str | None = None
    timeout_s: float = 120.0
    max_retries: int = 4
    backoff_s: float = 1.0
    max_backoff_s: float = 60.0
    temperature: float = 0.0
    max_tokens: int | None = None
    response_format: ResponseFormat = "json_object"

    def __post_init__(self) -> None:
        if not self.base_url.startswith(("http://", "https://")):
            raise ValueError(f"base_url must start with http:// or https://, got {self.base_url!r}")
        if not self.model:
            raise ValueError("model is empty: set VIDEO2STL_MODEL or pass --model")
        if not self.timeout_s > 0:
            raise ValueError(f"timeout_s must be positive, got {self.timeout_s}")
        if self.max_retries < 0:
            raise ValueError(f"max_retries must be non-negative, got {self.max_retries}")
        if self.backoff_s < 0 or self.max_backoff_s < 0:
            raise ValueError("backoff_s and max_backoff_s must be non-negative")
        if not 0.0 <= self.temperature <= 2.0:
            raise ValueError(f"temperature must lie in [0, 2], got {self.temperature}")

    @classmethod
    def from_env(
        cls, environ: Mapping[str, str] | None = None, **overrides: Any
    ) -> ClientConfig:
        """Read base URL, model and key from the environment; ``overrides`` that are not ``None``
        win over it."""
        env = os.environ if environ is None else environ
        given = {k: v for k, v in overrides.items() if v is not None}
        base_url = given.pop("base_url", env.get("VIDEO2STL_BASE_URL") or DEFAULT_BASE_URL)
        model = given.pop("model", env.get("VIDEO2STL_MODEL", ""))
        api_key = given.pop(
            "api_key", env.get("VIDEO2STL_API_KEY") or env.get("OPENAI_API_KEY") or None
        )
        return cls(base_url=base_url, model=model, api_key=api_key, **given)

    def with_model(self, model: str) -> ClientConfig:
        return replace(self, model=model)


def request_body(
    config: ClientConfig,
    messages: list[dict[str, Any]],
    schema: Mapping[str, Any] | None = None,
    schema_name: str = "response",
) -> dict[str, Any]:
    """The JSON body of a chat-completions request (the cache key covers all of it)."""
    body: dict[str, Any] = {
        "model": config.model,
        "messages": messages,
        "temperature": config.temperature,
    }
    if config.max_tokens is not None:
        body["max_tokens"] = config.max_tokens
    if config.response_format == "json_object":
        body["response_format"] = {"type": "json_object"}
    elif config.response_format == "json_schema":
        if schema is None:
            raise ValueError("response_format json_schema needs a schema")
        body["response_format"] = {
            "type": "json_schema",
            "json_schema": {"name": schema_name, "schema": dict(schema), "strict": False},
        }
    return body


def reply_text(response: Mapping[str, Any]) -> str:
    """The assistant text of a chat-completions response; ``ClientError`` when there is none."""
    choices = response.get("choices")
    if not isinstance(choices, list) or not choices or not isinstance(choices[0], dict):
        raise ClientError(f"the response has no choices: {_excerpt(json.dumps(response))}")
    message = choices[0].get("message")
    content = message.get("content") if isinstance(message, dict) else None
    if isinstance(content, str):
        return content
    if isinstance(content, list):
        parts = [p.get("text", "") for p in content if isinstance(p, dict) and p.get("type") == "text"]
        if parts:
            return "".join(parts)
    finish = choices[0].get("finish_reason")
    raise ClientError(f"the response's first choice has no text content (finish_reason {finish!r})")


def _excerpt(text: str, limit: int = 500) -> str:
    return text if len(text) <= limit else text[:limit] + "…"


class ChatClient:
    """Posts chat-completions requests with retries; ``sleep`` is injectable for tests."""

    def __init__(self, config: ClientConfig, sleep: Callable[[float], None] = time.sleep) -> None:
        self.config = config
        self._sleep = sleep

    @property
    def endpoint(self) -> str:
        return self.config.base_url.rstrip("/") + "/chat/completions"

    def _headers(self) -> dict[str, str]:
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if self.config.api_key:
            headers["Authorization"] = f"Bearer {self.config.api_key}"
        return headers

    def _delay(self, attempt: int, retry_after: str | None) -> float:
        delay = self.config.backoff_s * 2.0**attempt
        if retry_after is not None:
            try:
                delay = float(retry_after)
            except ValueError:
                pass
        return min(max(delay, 0.0), self.config.max_backoff_s)

    def create(self, body: Mapping[str, Any]) -> dict[str, Any]:
        """POST ``body`` and return the decoded JSON response, retrying transient failures."""
        data = json.dumps(body).encode("utf-8")
        failures: list[str] = []
        for attempt in range(self.config.max_retries + 1):
            request = urllib.request.Request(
                self.endpoint, data=data, headers=self._headers(), method="POST"
            )
            retry_after: str | None = None
            try:
                with urllib.request.urlopen(request, timeout=self.config.timeout_s) as reply:
                    payload = reply.read()
            except urllib.error.HTTPError as error:
                with error:
                    detail = _excerpt(error.read().decode("utf-8", "replace"))
                if error.code != 429 and error.code < 500:
                    raise ClientError(
                        f"{self.endpoint} answered HTTP {error.code}: {detail}"
                    ) from error
                retry_after = error.headers.get("Retry-After") if error.headers else None
                failures.append(f"HTTP {error.code}: {detail}")
            except TimeoutError:
                failures.append(f"timed out after {self.config.timeout_s} s")
            except urllib.error.URLError as error:
                failures.append(f"connection failed: {error.reason}")
            else:
                try:
                    decoded = json.loads(payload)
                except json.JSONDecodeError as error:
                    raise ClientError(
                        f"{self.endpoint} sent a body that is not JSON: {_excerpt(payload.decode('utf-8', 'replace'))}"
                    ) from error
                if not isinstance(decoded, dict):
                    raise ClientError(f"{self.endpoint} sent a JSON {type(decoded).__name__}, not an object")
                return decoded
            if attempt < self.config.max_retries:
                self._sleep(self._delay(attempt, retry_after))
        raise ClientError(
            f"{self.endpoint}: no reply after {self.config.max_retries + 1} attempts: "
            + "; ".join(failures)
        )
