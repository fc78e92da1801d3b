"""The README's Python example runs as written (in a temporary working directory)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)


def test_the_readme_has_one_short_python_example():
    blocks = _python_blocks()
    assert len(blocks) == 1
    assert len(blocks[0].strip().splitlines()) <= 14  # "a 10-line example": imports plus ten lines of work


@pytest.mark.slow
def test_the_readme_python_example_runs(tmp_path, monkeypatch):
    (tmp_path / "data_synthetic").symlink_to(ROOT / "data_synthetic")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(_python_blocks()[0], "README.md", "exec"), namespace)  # noqa: S102 - our own README
    takes = namespace["takes"]
    assert takes.angles.shape[0] == 5 and (tmp_path / "takes_out" / "take_4.bvh").is_file()
