"""Import direction (README "Adding an algorithm") and explicit randomness (every draw from a seeded stream), by AST."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: source folder -> package name
FOLDERS = {
    "morlbench": "morlbench",
    "algorithms": "morlbench.algorithms",
    "envs": "morlbench.envs",
    "reports": "morlbench.reports",
}
PURE = ("morlbench.metrics", "morlbench.stats", "morlbench.results")


def modules() -> list[tuple[str, Path]]:
    out = []
    for folder, package in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT / folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            out.append((".".join([package, *parts]), path))
    return out


def imports_of(name: str, path: Path) -> list[str]:
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join([*base, node.module] if node.module else base)
            else:
                mod = node.module or ""
            found.append(mod)
            found += [f"{mod}.{a.name}" for a in node.names]
    return found


def within(mod: str, prefix: str) -> bool:
    return mod == prefix or mod.startswith(prefix + ".")


def forbidden_for(name: str) -> list[str]:
    project = ["morlbench.algorithms", "morlbench.envs", "morlbench.reports", "morlbench.runner",
               "morlbench.results", "morlbench.evaluation", "morlbench.cli", "morlbench.sweep",
               "morlbench.registry", "morlbench.configs", "morlbench.metrics", "morlbench.stats",
               "morlbench.checkpoint", "morlbench.executors", "morlbench.reeval"]
    if within(name, "morlbench.core"):
        return [*project, "mo_gymnasium", "gymnasium", "wandb", "pandas", "matplotlib"]
    if within(name, "morlbench.algorithms"):
        return [p for p in project if p != "morlbench.algorithms"] + ["mo_gymnasium", "gymnasium", "wandb"]
    if within(name, "morlbench.envs"):
        return ["morlbench.algorithms", "morlbench.reports", "morlbench.runner", "morlbench.cli", "wandb"]
    if any(within(name, p) for p in PURE):
        return ["torch", "morlbench.core", "morlbench.algorithms", "morlbench.envs", "morlbench.runner"]
    if within(name, "morlbench.reports"):
        return ["torch", "morlbench.core", "morlbench.algorithms", "morlbench.envs", "morlbench.runner"]
    return []


#: the only package that may import morl-baselines (the optional ``reference`` extra).
REFERENCE_PKG = "morlbench.algorithms.reference"


@pytest.mark.parametrize(("name", "path"), modules(), ids=[m for m, _ in modules()])
def test_import_direction(name, path):
    forbidden = forbidden_for(name) + ([] if within(name, REFERENCE_PKG) else ["morl_baselines"])
    if within(name, REFERENCE_PKG):  # it drives a Gymnasium-based library, which needs Gymnasium envs and wrappers
        forbidden = [f for f in forbidden if f not in ("gymnasium", "mo_gymnasium")]
    bad = [m for m in imports_of(name, path) for f in forbidden if within(m, f)]
    if within(name, "morlbench.algorithms"):
        own = REFERENCE_PKG if within(name, REFERENCE_PKG) else name
        bad += [m for m in imports_of(name, path)
                if within(m, "morlbench.algorithms") and m not in ("morlbench.algorithms",) and not within(m, own)]
    assert not bad, f"{name} imports {sorted(set(bad))}"


ALLOWED_NP_RANDOM = {"Generator", "PCG64", "SeedSequence", "BitGenerator"}
TORCH_RANDOM = {"rand", "randn", "randint", "randperm", "multinomial", "normal", "bernoulli", "rand_like",
                "randn_like", "randint_like", "poisson"}


#: seeding (not drawing) the global generators is allowed where morl-baselines' agents draw from them.
SEEDS_GLOBALS = ROOT / "algorithms" / "reference" / "_common.py"


def _random_calls(path: Path) -> list[str]:
    bad = []
    allowed_np = ALLOWED_NP_RANDOM | ({"seed"} if path == SEEDS_GLOBALS else set())
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Attribute) and f.value.attr == "random":
            if isinstance(f.value.value, ast.Name) and f.value.value.id in ("np", "numpy"):
                if f.attr not in allowed_np:
                    bad.append(f"np.random.{f.attr} (line {node.lineno})")
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
            if f.value.id == "random" and not (path == SEEDS_GLOBALS and f.attr == "seed"):
                bad.append(f"random.{f.attr} (line {node.lineno})")
            explicit = any(k.arg == "generator" for k in node.keywords)
            if f.value.id == "torch" and f.attr in TORCH_RANDOM and not explicit:
                bad.append(f"torch.{f.attr} without generator= (line {node.lineno})")
    return bad


@pytest.mark.parametrize(
    "path",
    sorted([*(ROOT / "morlbench" / "core").rglob("*.py"), *(ROOT / "algorithms").rglob("*.py")]),
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_randomness_is_explicit(path):
    assert not _random_calls(path)


def test_package_init_is_light_and_cli_imports_lazily():
    code = (
        "import sys, morlbench, morlbench.cli, morlbench.registry; "
        "heavy = [m for m in ('torch', 'mo_gymnasium', 'matplotlib', 'pandas', 'gymnasium') if m in sys.modules]; "
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"importing the CLI pulled in {out}"
