"""The README's Python example runs as written (and its comments' numbers hold)."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_python_block_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) == 1
    exec(compile(blocks[0], "README.md", "exec"), {})
    lines = capsys.readouterr().out.splitlines()
    assert float(lines[0]) == pytest.approx(118, abs=1)
    f0, lam = (float(v) for v in lines[2].split())
    assert f0 == pytest.approx(117.9, abs=0.1) and lam == pytest.approx(0.38, abs=0.01)
