"""Imports only point down the layers of stick_mj/ (scripts/layers.py reads them; docs/modules.md)."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "scripts"))

import layers  # noqa: E402

KNOWN_UPWARD: dict[tuple[str, str], str] = {}
"""Upward imports that exist, each with the move that removes it: none are left (issue 26). The list only
shrinks: an entry whose import is gone fails the test too, so that it is struck off."""


def test_every_package_module_is_in_a_layer():
    for name in layers.modules():
        layers.layer_index(name)  # raises for a subpackage that is not a layer


def test_no_module_imports_from_a_higher_layer():
    found = {(e.source, e.target): e.line for e in layers.upward(layers.imports())}
    new = [f"{s} line {line} imports {t}" for (s, t), line in found.items() if (s, t) not in KNOWN_UPWARD]
    assert not new, "upward imports (order: " + " < ".join(layers.LAYERS) + "):\n" + "\n".join(new)
    gone = [f"{s} -> {t}" for s, t in KNOWN_UPWARD if (s, t) not in found]
    assert not gone, "no longer upward, strike off KNOWN_UPWARD: " + ", ".join(gone)


def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    for name, text in files.items():
        path = tmp_path / "stick_mj" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return tmp_path


def test_deferred_relative_and_from_package_imports_all_count(tmp_path):
    root = _package(tmp_path, {
        "__init__.py": "", "world/__init__.py": "", "infra/__init__.py": "", "commands/__init__.py": "",
        "infra/errors.py": "def f():\n    from stick_mj.commands import cli\n",
        "world/agents.py": "from . import rules\nfrom ..infra.errors import f\nimport stick_mj\n",
        "world/rules.py": "X = 1\n",
        "commands/cli.py": "import stick_mj.world.agents as a\nfrom stick_mj.world.rules import X\n",
    })
    edges = {(e.source, e.target, e.line) for e in layers.imports(root)}
    assert edges == {
        ("stick_mj.infra.errors", "stick_mj.commands.cli", 2),
        ("stick_mj.world.agents", "stick_mj.world.rules", 1),
        ("stick_mj.world.agents", "stick_mj.infra.errors", 2),
        ("stick_mj.world.agents", "stick_mj", 3),
        ("stick_mj.commands.cli", "stick_mj.world.agents", 1),
        ("stick_mj.commands.cli", "stick_mj.world.rules", 2),
    }
    assert [(e.source, e.target) for e in layers.upward(layers.imports(root))] == [
        ("stick_mj.infra.errors", "stick_mj.commands.cli")]
    counts = layers.layer_counts(layers.imports(root))
    assert counts[("commands", "world")] == 2 and counts[("world", "stick_mj")] == 1


def test_a_folder_that_is_no_layer_is_an_error(tmp_path):
    root = _package(tmp_path, {"__init__.py": "", "misc/__init__.py": "", "misc/helpers.py": ""})
    with pytest.raises(ValueError, match="'misc' is not a layer"):
        [layers.layer_index(name) for name in layers.modules(root)]
