"""Docstring examples and the README quick start run as written."""

import doctest
import importlib
import pathlib
import pkgutil
import re

import pytest

import jaxspline

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: Every module of the package (found by walking it, not kept by hand).
MODULES = sorted(
    m.name for m in pkgutil.walk_packages(jaxspline.__path__, prefix="jaxspline.")
)


def test_every_module_is_found():
    assert {"jaxspline._spline", "jaxspline.manifolds._so3", "jaxspline._fast"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    """Every ``>>>`` example in every module runs and prints what it says."""
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


def test_readme_python_blocks_run():
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})
