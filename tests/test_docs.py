"""Docstring examples and the README quick start run as written."""

import doctest
import functools
import importlib
import pathlib
import pkgutil
import re

import pytest

import jaxspline

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: Every module of the package (found by walking it, not kept by hand).
MODULES = sorted(m.name for m in pkgutil.walk_packages(jaxspline.__path__, prefix="jaxspline."))


def test_every_module_is_found():
    assert {"jaxspline._spline", "jaxspline.manifolds._so3", "jaxspline._fast"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    """Every ``>>>`` example in every module runs and prints what it says."""
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0


#: A number as Python prints it (arrays included: ``0.``, ``-1.5e-16``), or as a README comment
#: writes it (``~1e-16``, ``2.62``); not one glued to a name (the 0 of ``v_0``).
_NUMBER = re.compile(r"(?<![\w.])(~?)([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")


def _claims(comment):
    """The values a README ``print(...)  # comment`` states: the numbers before the comment's
    first ':' (what follows is prose), each ``(approximate, value, decimals)``."""
    head = comment.split(":", 1)[0]
    out = []
    for tilde, number in _NUMBER.findall(head):
        decimals = len(number.split(".")[1]) if "." in number and "e" not in number.lower() else 0
        out.append((bool(tilde), float(number), decimals))
    return out


def _check_printed(printed, comment):
    """Asserts that ``printed`` (the text of one print call) says what its README comment says.

    ``~X`` claims the order of magnitude: every printed number is at most 10·X in size (one
    claim covers a printed array). A plain number claims the printed value rounded to the digits
    shown (half a unit of the last digit). A comment that ends in ``...`` is also the beginning
    of the printed text."""
    got = [float(x) for _, x in _NUMBER.findall(printed)]
    claims = _claims(comment)
    assert claims and got, (printed, comment)
    if len(claims) == 1 and claims[0][0]:
        assert max(abs(x) for x in got) <= 10 * claims[0][1], (printed, comment)
    else:
        assert len(got) >= len(claims), (printed, comment)
        for (approximate, want, decimals), x in zip(claims, got, strict=False):
            if approximate:
                assert abs(x) <= 10 * abs(want), (printed, comment)
            else:
                assert abs(x - want) <= 0.5 * 10.0**-decimals, (x, want, comment)
    if comment.rstrip().endswith("..."):
        assert printed.startswith(comment.rstrip()[:-3].rstrip()), (printed, comment)


def test_readme_check_of_printed_values():
    """The checker itself: it accepts what the README convention allows and rejects a value off
    by one unit of the last digit shown, a magnitude 10x over, and a wrong message."""
    _check_printed("1.4422 2.6168 1.1180", "|v_0| = 1.44, 2.62, |v_1| = 1.12")
    _check_printed("[[0. -2.2e-16]\n [0. 0.]]", "~1e-16: the interpolation conditions (1)")
    _check_printed("at index 1: bad (knot 2) (`check` failed)", "at index 1: bad (knot 2) ...")
    for printed, comment in [
        ("1.4422 2.6268 1.1180", "|v_0| = 1.44, 2.62, |v_1| = 1.12"),
        ("[[0. 1.1e-15]]", "~1e-16: the interpolation conditions"),
        ("at index 0: bad (knot 2)", "at index 1: bad (knot 2) ..."),
        ("318.7 -> 67.4", "318.7 -> 67.3: drops"),
    ]:
        with pytest.raises(AssertionError):
            _check_printed(printed, comment)


def _capture(printed, *args, **kwargs):
    printed.append(" ".join(str(a) for a in args))


def test_readme_python_blocks_run_and_print_what_they_say():
    """Every ```python block of README.md runs as written, and every ``print(...)`` in it that
    carries a comment prints what the comment says (see :func:`_check_printed`)."""
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks
    checked = 0
    for block in blocks:
        comments = re.findall(r"^print\(.*\)\s+#\s*(.*)$", block, flags=re.M)
        printed = []
        capture = functools.partial(_capture, printed)
        exec(compile(block, "README.md", "exec"), {"print": capture})
        assert len(printed) == len(comments), block
        for out, comment in zip(printed, comments, strict=True):
            _check_printed(out, comment)
            checked += 1
    assert checked >= 6


def test_the_docs_site_references_every_public_name():
    """docs/api holds a ``::: jaxspline.NAME`` entry for every name ``jaxspline`` and
    ``jaxspline.manifolds`` export (``jaxspline.io`` is documented as a whole), every page of
    mkdocs.yml's nav exists, and each README section the pages include is marked in README.
    (The build itself, ``mkdocs build --strict``, runs in CI: .ci/run.)"""
    import jaxspline.manifolds as jm

    api = (ROOT / "docs" / "api" / "jaxspline.md").read_text()
    manifolds = (ROOT / "docs" / "api" / "manifolds.md").read_text()
    exported = [n for n in dir(jm) if not n.startswith("_") and isinstance(getattr(jm, n), type)]
    missing = [n for n in exported if f"::: jaxspline.manifolds.{n}\n" not in manifolds]
    missing += [  # the manifolds exported at the top level are documented on their page
        n
        for n in jaxspline.__all__
        if f"::: jaxspline.{n}\n" not in api and f"::: jaxspline.manifolds.{n}\n" not in manifolds
    ]
    missing = [n for n in missing if n != "MatrixLieGroup"]  # a base class, documented by SO3, SE3
    assert not missing, f"public names without an API entry in docs/api: {missing}"
    assert "::: jaxspline.io\n" in (ROOT / "docs" / "api" / "io.md").read_text()
    nav = re.findall(r":\s+(\S+\.(?:md|ipynb))\s*$", (ROOT / "mkdocs.yml").read_text(), re.M)
    assert len(nav) >= 19 and all((ROOT / "docs" / page).is_file() for page in nav), nav
    readme = (ROOT / "README.md").read_text()
    for page in (ROOT / "docs").glob("*.md"):
        for section in re.findall(r'--8<-- "README.md:(\w+)"', page.read_text()):
            assert f"[start:{section}]" in readme and f"[end:{section}]" in readme, section


def test_every_public_function_has_a_runnable_example():
    """Each public function of ``jaxspline`` and ``jaxspline.io`` carries a ``>>>`` example
    (run by :func:`test_docstring_examples`), and so do the classes a user builds; the result
    records (``TuneHistory``, ``FitInfo``, ``RetimeInfo``) and the abstract ``Manifold`` are
    described by their attributes."""
    import inspect

    import jaxspline.io

    records = {"TuneHistory", "FitInfo", "RetimeInfo", "Manifold"}
    bare = [
        f"{mod.__name__}.{name}"
        for mod in (jaxspline, jaxspline.io)
        for name in mod.__all__
        if (inspect.isfunction(getattr(mod, name)) or inspect.isclass(getattr(mod, name)))
        and name not in records
        and ">>>" not in (getattr(mod, name).__doc__ or "")
    ]
    assert not bare, f"public names without a >>> example: {bare}"
