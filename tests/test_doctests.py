"""The ``>>>`` examples in the package's docstrings run (``doctest``), module by module.

The modules are found by scanning src/flexreshape for ``>>>``, so a prompt added anywhere is run
from then on. A module listed in SKIP has prompts that do not run as written; the reason says why.
"""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

# module -> why its prompts are not run
SKIP: dict[str, str] = {}


def modules_with_prompts() -> list[str]:
    found = []
    for path in sorted((SRC / "flexreshape").rglob("*.py")):
        if ">>>" in path.read_text(encoding="utf-8"):
            rel = path.relative_to(SRC).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            found.append(".".join(parts))
    return found


MODULES = modules_with_prompts()


def test_the_scan_finds_the_uncertain_core():
    assert "flexreshape.uncertain" in MODULES


@pytest.mark.parametrize("module", MODULES)
def test_docstring_examples_run(module):
    if module in SKIP:
        pytest.skip(SKIP[module])
    mod = importlib.import_module(module)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE,
                             report=True, verbose=False)
    assert result.attempted > 0, f"{module}: no example found although the file has '>>>'"
    assert result.failed == 0, f"{module}: {result.failed} of {result.attempted} examples failed"
