"""The layers of stick_mj/ as its code has them: who imports whom, read from the source (ast).

    .venv/bin/python scripts/layers.py [-o docs/img/layers.png]

Draws the subpackages as bands, the lowest first at the bottom, with their modules inside and a
line for every import between two modules (grey when it points down, red when it points up), and
prints the count of imports between each pair of layers and every upward import. An import is
every ``import`` or ``from ... import`` of a ``stick_mj`` module anywhere in a module, inside
functions too: a deferred import is still a dependency. ``from stick_mj.x import y`` counts as an
import of the module ``stick_mj.x.y`` when ``y`` is a module, else of ``stick_mj.x``. The package
root (``stick_mj/__init__.py``, the version) may be imported by any layer; ``__main__`` sits on top.
tests/test_layers.py checks the same graph (docs/modules.md).
"""

from __future__ import annotations

import argparse
import ast
import collections
import io
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "stick_mj"
LAYERS = ("infra", "world", "simulation", "planning", "visual", "analysis", "climbers", "commands")
"""The subpackages bottom-up: a module may import its own layer and those before it (docs/modules.md)."""


@dataclass(frozen=True)
class Import:
    """One import statement's edge: ``source`` imports ``target`` (dotted module names) at ``line``."""

    source: str
    target: str
    line: int

    @property
    def upward(self) -> bool:
        """Whether the target's layer is above the source's (the package root is below everything)."""
        return layer_index(self.target) > layer_index(self.source)


def module_name(path: Path, root: Path = ROOT) -> str:
    """``stick_mj/world/agents.py`` -> ``stick_mj.world.agents`` (a package's ``__init__`` is the package)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_index(module: str) -> int:
    """The module's layer as an index of :data:`LAYERS`: -1 for the package root, len for ``__main__``."""
    parts = module.split(".")
    if len(parts) == 1:
        return -1
    if parts[1] == "__main__":
        return len(LAYERS)
    if parts[1] not in LAYERS:
        raise ValueError(f"{module}: {parts[1]!r} is not a layer of {PACKAGE} ({', '.join(LAYERS)})")
    return LAYERS.index(parts[1])


def modules(root: Path = ROOT) -> dict[str, Path]:
    """Every module of the package by dotted name."""
    return {module_name(p, root): p for p in sorted((root / PACKAGE).rglob("*.py"))}


def imports(root: Path = ROOT) -> list[Import]:
    """Every import of a package module by a package module, in file and line order."""
    known = modules(root)
    edges = []
    for source, path in known.items():
        package = source if path.name == "__init__.py" else source.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            for target in _targets(node, package, known):
                if target != source:
                    edges.append(Import(source, target, node.lineno))
    return sorted(set(edges), key=lambda e: (e.source, e.line, e.target))


def _targets(node: ast.AST, package: str, known: dict[str, Path]) -> list[str]:
    """The package modules one ``import`` node names."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom):
        base = node.module or ""
        if node.level:
            up = package.split(".")[: len(package.split(".")) - node.level + 1]
            base = ".".join(up + ([node.module] if node.module else []))
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
    else:
        return []
    return [_owning_module(n, known) for n in names if n == PACKAGE or n.startswith(PACKAGE + ".")]


def _owning_module(name: str, known: dict[str, Path]) -> str:
    """The longest known module that ``name`` is or lies in."""
    while name not in known and "." in name:
        name = name.rpartition(".")[0]
    return name


def upward(edges: list[Import]) -> list[Import]:
    """The imports that point to a higher layer."""
    return [e for e in edges if e.upward]


def layer_counts(edges: list[Import]) -> dict[tuple[str, str], int]:
    """Imports between layers: (importing layer, imported layer) -> how many module edges."""
    names = (PACKAGE, *LAYERS, "__main__")
    return dict(collections.Counter((names[layer_index(e.source) + 1], names[layer_index(e.target) + 1])
                                    for e in edges))


def draw(edges: list[Import], out: Path, root: Path = ROOT) -> None:
    """The picture: a band per layer (bottom-up), a box per module, a line per import."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stick_mj.infra.atomic import write_bytes

    by_layer: dict[str, list[str]] = {name: [] for name in LAYERS}
    for name in modules(root):
        parts = name.split(".")
        if len(parts) == 3:
            by_layer[parts[1]].append(parts[2])
    counts = layer_counts(edges)
    width = max(len(v) for v in by_layer.values())
    fig, ax = plt.subplots(figsize=(2.0 + 1.55 * width, 1.1 * len(LAYERS)))
    place = {}
    for row, name in enumerate(LAYERS):
        ax.add_patch(plt.Rectangle((-0.5, row - 0.42), width + 2.6, 0.84, color=f"C{row}", alpha=0.12, lw=0))
        ax.text(-0.4, row, name, ha="left", va="center", fontsize=11, weight="bold")
        for col, mod in enumerate(by_layer[name]):
            x = 1.0 + col * width / max(len(by_layer[name]), 1)
            place[f"{PACKAGE}.{name}.{mod}"] = (x, row)
            ax.text(x, row, mod, ha="left", va="center", fontsize=7.5,
                    bbox={"boxstyle": "round,pad=0.25", "fc": "white", "ec": f"C{row}", "lw": 0.8})
        below = sorted(((counts[(name, t)], t) for t in LAYERS[:row] if (name, t) in counts), reverse=True)
        ax.text(width + 2.0, row, "\n".join(f"-> {t} {n}" for n, t in below[:4]), ha="right", va="center",
                fontsize=6.5, color="0.3")
    for e in edges:
        if e.source in place and e.target in place:
            (x0, y0), (x1, y1) = place[e.source], place[e.target]
            ax.annotate("", (x1 + 0.3, y1 + 0.12 * (y0 > y1) - 0.12 * (y0 < y1)), (x0 + 0.3, y0),
                        arrowprops={"arrowstyle": "-|>", "lw": 1.6 if e.upward else 0.4,
                                    "color": "red" if e.upward else "0.55", "alpha": 0.9 if e.upward else 0.25,
                                    "shrinkA": 4, "shrinkB": 2,
                                    "connectionstyle": f"arc3,rad={0.12 if y0 == y1 else 0.0}"})
    ax.set_xlim(-0.6, width + 2.2)
    ax.set_ylim(-0.6, len(LAYERS) - 0.4)
    ax.axis("off")
    ax.set_title(f"{PACKAGE}: layers bottom-up, {len(edges)} imports between modules "
                 f"({len(upward(edges))} upward, red); right: imports into each lower layer", fontsize=10)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    write_bytes(out, buffer.getvalue())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--out", type=Path, default=ROOT / "docs/img/layers.png")
    args = parser.parse_args(argv)
    edges = imports()
    for (src, dst), n in sorted(layer_counts(edges).items()):
        print(f"{src:>10} -> {dst:<10} {n}")
    for e in upward(edges):
        print(f"upward: {e.source} line {e.line} imports {e.target}")
    draw(edges, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
