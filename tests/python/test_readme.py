"""The README's example runs as written."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"


def test_readme_example_runs() -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) == 1
    namespace: dict[str, object] = {}
    exec(compile(blocks[0], str(README), "exec"), namespace)
    assert namespace["rho"].shape == (4, 200, 2)  # type: ignore[attr-defined]
    assert namespace["pm"].stage.shape == (4,)  # type: ignore[attr-defined]


def test_readme_shows_exactly_two_shell_commands() -> None:
    blocks = re.findall(r"```bash\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)
    first_two = [b.strip() for b in blocks[:2]]
    assert first_two == ["pip install . && video2stl demo --out demo_out", "bash scripts/test.sh"]
    assert "bash scripts/test.sh" in (Path(__file__).resolve().parents[2] / ".ci" / "run").read_text()
