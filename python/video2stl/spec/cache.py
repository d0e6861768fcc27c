"""Content-addressed cache of every VLM request and response, for offline, deterministic replays.

The key of a request is the SHA-256 of the canonical JSON of
``{"source_sha256", "prompt_version", "model", "request"}``: the digest of the input (the video
file for Stage 1, the trace document for Stage 2), the prompt version string
(:func:`video2stl.spec.prompts.prompt_version`), the model name and the complete request body.
An entry is one JSON file ``<root>/<key[:2]>/<key>.json`` written atomically; it stores the key
material (with image data replaced by its digest, to keep entries small) and the raw response.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from video2stl.errors import Video2STLError
from video2stl.spec.atomic_io import write_json_atomic

DEFAULT_CACHE_DIR_ENV = "VIDEO2STL_CACHE_DIR"


class OfflineCacheMiss(Video2STLError, LookupError):
    """Offline mode needed a response that the cache does not hold."""


def default_cache_dir() -> Path:
    """``$VIDEO2STL_CACHE_DIR``, else ``~/.cache/video2stl/vlm``."""
    configured = os.environ.get(DEFAULT_CACHE_DIR_ENV)
    return Path(configured) if configured else Path.home() / ".cache" / "video2stl" / "vlm"


def canonical_json(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def cache_key(
    source_sha256: str, prompt_version: str, model: str, request: Mapping[str, Any]
) -> str:
    material = {
        "source_sha256": source_sha256,
        "prompt_version": prompt_version,
        "model": model,
        "request": request,
    }
    return hashlib.sha256(canonical_json(material).encode("utf-8")).hexdigest()


def _without_image_data(request: Mapping[str, Any]) -> dict[str, Any]:
    slim = copy.deepcopy(dict(request))
    for message in slim.get("messages", []):
        content = message.get("content") if isinstance(message, dict) else None
        if not isinstance(content, list):
            continue
        for part in content:
            image = part.get("image_url") if isinstance(part, dict) else None
            if isinstance(image, dict) and isinstance(image.get("url"), str):
                url = image["url"]
                if url.startswith("data:"):
                    digest = hashlib.sha256(url.encode("ascii", "replace")).hexdigest()
                    image["url"] = f"<data url, sha256 {digest}>"
    return slim


class ResponseCache:
    """A directory of cached responses; ``offline`` makes a miss an :class:`OfflineCacheMiss`."""

    def __init__(self, root: str | os.PathLike[str], *, offline: bool = False) -> None:
        self.root = Path(root)
        self.offline = offline

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        """The cached response for ``key``, or ``None``; a corrupt entry is a ``ValueError``."""
        entry = self.path(key)
        if not entry.is_file():
            return None
        try:
            stored = json.loads(entry.read_text(encoding="utf-8"))
        except json.JSONDecodeError as error:
            raise ValueError(f"cache entry {entry} is not valid JSON: {error}") from error
        response = stored.get("response") if isinstance(stored, dict) else None
        if not isinstance(response, dict) or stored.get("key") != key:
            raise ValueError(f"cache entry {entry} is malformed (no response or a wrong key)")
        return response

    def put(
        self,
        key: str,
        *,
        source_sha256: str,
        prompt_version: str,
        request: Mapping[str, Any],
        response: Mapping[str, Any],
    ) -> Path:
        """Store ``response`` under ``key`` atomically; returns the entry's path."""
        return write_json_atomic(
            self.path(key),
            {
                "key": key,
                "source_sha256": source_sha256,
                "prompt_version": prompt_version,
                "request": _without_image_data(request),
                "response": dict(response),
            },
        )
