"""The README's Python example runs as printed (on the SUN3D recording, when it is there)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.pipeline.test_real_data import DATA

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.DOTALL)


@pytest.mark.skipif(DATA is None, reason="the SUN3D recording is not next to the repository")
def test_the_streaming_example_localizes_the_query_visit(capsys) -> None:
    (code,) = python_blocks()
    assert len([line for line in code.splitlines() if line.strip()]) <= 13
    code = code.replace('"../shared/data/sun3d_studyroom"', repr(str(DATA)))
    exec(compile(code, str(README), "exec"), {})  # noqa: S102 (running the README's own example is the test)
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 50
    final_cm = float(re.search(r"error ([\d.]+) cm", lines[-1]).group(1))
    assert final_cm < 8.0
