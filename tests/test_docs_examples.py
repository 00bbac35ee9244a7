"""Every TOML and Python example in the README and docs/ runs as printed (issue 15)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from twin import scenario
from twin.experiments import sweep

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


def _viewer_shots() -> tuple[tuple[str, tuple[str, ...]], ...]:
    """scripts/make_pictures.py's VIEWER_SHOTS and LIVE_SHOT, read without importing it (it
    needs matplotlib, which the test install does not have)."""
    import ast
    tree = ast.parse((ROOT / "scripts" / "make_pictures.py").read_text(encoding="utf-8"))
    found = {}
    for node in tree.body:
        name = getattr(getattr(node, "target", None), "id", "")
        if isinstance(node, ast.AnnAssign) and name in ("VIEWER_SHOTS", "LIVE_SHOT"):
            found[name] = ast.literal_eval(node.value)
    assert set(found) == {"VIEWER_SHOTS", "LIVE_SHOT"}, found
    return (*found["VIEWER_SHOTS"], found["LIVE_SHOT"])


def test_viewer_screenshots_are_printed_next_to_their_commands() -> None:
    """docs/usage.md shows each viewer screenshot right after a bash block holding exactly the
    commands scripts/make_pictures.py ran to take it, and the picture is in the repository; so
    does the README wherever it shows one."""
    shots = _viewer_shots()
    assert len(shots) >= 4
    shown = 0
    for page, prefix in ((ROOT / "docs" / "usage.md", "../"), (ROOT / "README.md", "")):
        text = page.read_text(encoding="utf-8")
        for picture, commands in shots:
            link_text = f"({prefix}scripts/pictures/{picture})"
            if page.name == "README.md" and link_text not in text:
                continue
            block = "```bash\n" + "".join(c + "\n" for c in commands) + "```\n\n!["
            at = text.find(block)
            assert at >= 0, (page.name, picture, commands)
            link = text[at + len(block) - 2:].split("\n", 1)[0]
            assert link.endswith(link_text), (page.name, link)
            assert (ROOT / "scripts" / "pictures" / picture).stat().st_size > 50_000
            shown += 1
    assert shown >= len(shots) + 1                      # every one in docs, one in the README
