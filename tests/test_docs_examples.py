"""Every TOML and Python example in the README and docs/ runs as printed (issue 15)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from twin import scenario, sweep

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _blocks(lang: str) -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for i, m in enumerate(re.finditer(rf"```{lang}\n(.*?)```", text, re.S)):
            out.append((f"{page.name}#{i}", m.group(1)))
    return out


TOML = _blocks("toml")
PYTHON = _blocks("python")


def test_there_are_examples() -> None:
    assert len(TOML) >= 3 and len(PYTHON) >= 4


@pytest.mark.parametrize("where,text", TOML, ids=[w for w, _ in TOML])
def test_toml_example_is_valid(where: str, text: str) -> None:
    """A sweep example loads as a sweep, a scenario example as a scenario; a fragment (one
    section) as a scenario with a duration and a reference added."""
    import tomllib
    data = tomllib.loads(text)
    if "base" in data:
        sweep.parse(data, name="example", base_dir=ROOT / "twin" / "scenarios")
    elif "duration_s" in data:
        scenario.parse(data, name="example")
    else:
        scenario.parse({"duration_s": 0.1, "reference": {"kind": "simple-sine"},
                        "controller": {"kind": "pid"}, **data}, name="example")


@pytest.mark.parametrize("where,text", PYTHON, ids=[w for w, _ in PYTHON])
def test_python_example_runs(where: str, text: str, tmp_path: Path,
                             monkeypatch: pytest.MonkeyPatch) -> None:
    import runpy
    monkeypatch.chdir(tmp_path)
    script = tmp_path / "example.py"             # a file, as a user would save it
    script.write_text(text, encoding="utf-8")
    runpy.run_path(str(script), run_name="example")
