"""The public namespace is documented: every public name has a docstring example, and the
documentation site builds without a warning.

The public namespace is ``workbench.__all__`` and the ``__all__`` of each room
(``workbench.<room>`` for the rooms of ``workbench._SUBPACKAGES``). A public function, class
or module must have a numpydoc ``Examples`` section with at least one ``>>>`` line that
``pytest --doctest-modules`` collects from the module that defines it (so the example is run
by the suite, not only shown). Two categories are exempt, by rule and not by name:

* exception classes (subclasses of ``BaseException``): what they document is when they are
  raised, and the functions that raise them show it in their own examples;
* module constants (anything that is not a module, a class or a callable): a number, tuple
  or dict carries no docstring of its own; the room's docstring and the API page say what it
  holds.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import os
import re
import shutil
import subprocess
import sys
import types
import warnings
from pathlib import Path

import workbench

ROOT = Path(__file__).resolve().parents[1]
ROOMS = ["workbench", *(f"workbench.{s}" for s in workbench._SUBPACKAGES)]
GENERATED = ("api", "examples", "gallery.md", "schema.md", "kinds_table.md", "_build")
_EXAMPLES = re.compile(r"^Examples\n-{3,}\n(.*)", re.S | re.M)


def _exempt(obj) -> bool:
    if isinstance(obj, type) and issubclass(obj, BaseException):
        return True  # exception classes
    return not (isinstance(obj, types.ModuleType) or inspect.isclass(obj) or callable(obj))


def public_names():
    """(qualified public name, object) for every public name of every room."""
    out = []
    for room in ROOMS:
        mod = importlib.import_module(room)
        for name in mod.__all__:
            out.append((f"{room}.{name}", getattr(mod, name)))
    return out


def _collected_example(obj) -> bool:
    """Whether the object's docstring has an Examples section that doctest collects."""
    doc = inspect.getdoc(obj) or ""
    m = _EXAMPLES.search(doc)
    if not (m and ">>>" in m.group(1)):
        return False
    module = obj if isinstance(obj, types.ModuleType) else sys.modules[obj.__module__]
    target = module.__name__ if obj is module else f"{module.__name__}.{obj.__qualname__}"
    tests = doctest.DocTestFinder().find(module)
    return any(t.name == target and t.examples for t in tests)


def test_public_names_are_found():
    names = dict(public_names())
    assert len(names) > 150
    assert "workbench.pipeline.load_design" in names and "workbench.sim.simulate" in names


def test_every_public_name_has_a_docstring_example():
    missing = sorted(
        name for name, obj in public_names() if not _exempt(obj) and not _collected_example(obj)
    )
    assert not missing, "public names without a docstring example"


def _numpydoc_problems(doc: str) -> list[str]:
    """What numpydoc warns about in ``doc``, and prose it would read as a parameter entry."""
    from numpydoc.docscrape import NumpyDocString

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parsed = NumpyDocString(doc)
    out = [str(w.message) for w in caught]
    for section in ("Parameters", "Other Parameters", "Returns", "Yields", "Raises", "Attributes"):
        for entry in parsed[section]:
            # a name is one identifier or a comma-separated list of them; a sentence that
            # lost its section heading shows up here as a "name" with spaces
            if " " in entry.name.replace(", ", ",") and not entry.type:
                out.append(f"{section}: {entry.name[:60]!r} reads as an entry")
    return out


def test_public_docstrings_parse_as_numpydoc():
    problems = {
        name: _numpydoc_problems(inspect.getdoc(obj) or "")
        for name, obj in public_names()
        if not _exempt(obj) and not isinstance(obj, types.ModuleType)
    }
    assert not {name: p for name, p in problems.items() if p}


def test_a_stray_paragraph_is_a_problem():
    doc = "Fly.\n\nParameters\n----------\nx : float\n    m.\n\nEach flight is one call.\n"
    assert _numpydoc_problems(doc)
    assert not _numpydoc_problems("Fly.\n\nParameters\n----------\nx, y : float\n    m.\n")


def test_the_exemption_rule():
    assert _exempt(workbench.errors.WorkbenchError)
    assert _exempt(workbench.vehicles.OVERRIDES)
    assert not _exempt(workbench.vehicles.load)
    assert not _exempt(workbench.vehicles)
    assert _collected_example(workbench.vehicles.load)
    assert not _collected_example(test_the_exemption_rule)


def test_docs_site_builds_without_warnings(tmp_path):
    """The site (``make docs``) without executing the notebooks and without the gallery:
    every docstring parses, every page and cross-reference between pages resolves, every
    public name gets its page. The notebooks themselves run in tests/test_notebook.py."""
    # a copy of docs/ without its generated files, so the build writes nothing into the tree
    src = tmp_path / "docs"
    shutil.copytree(ROOT / "docs", src, ignore=shutil.ignore_patterns(*GENERATED))
    env = dict(
        os.environ,
        WORKBENCH_ROOT=str(ROOT),
        WORKBENCH_DOCS_EXECUTE="0",
        WORKBENCH_DOCS_GALLERY=str(tmp_path / "no-gallery"),
        OPENBLAS_NUM_THREADS="1",
    )
    out = tmp_path / "html"
    cmd = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html"]
    cmd += ["-d", str(tmp_path / "doctrees"), str(src), str(out)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-4000:]
    pages = {p.stem for p in (out / "api" / "generated").glob("*.html")}
    for name, obj in public_names():
        if name.startswith("workbench.") and name.count(".") == 1:
            continue  # the top level re-exports: its page links to the rooms' pages
        first = f"{obj.__name__}" if isinstance(obj, types.ModuleType) else name
        assert name in pages or first in pages or _documented_elsewhere(name, pages), name
    for page in ("index", "getting_started", "gallery", "api/index", "user_guide/schema"):
        assert (out / f"{page}.html").exists(), page
    assert (out / "examples" / "crazyflie_wind.html").exists()


def _documented_elsewhere(name: str, pages: set) -> bool:
    """A name that is the same object as an earlier public name links to that one's page."""
    obj = dict(public_names())[name]
    return any(other in pages for other, o in public_names() if o is obj and other != name)


# Every public function documents its arguments and its result. The rule, checked on the
# functions of ``public_names()`` (each object once):
#
# * every argument other than ``self``/``cls`` appears by name in ``Parameters``; a ``*args``
#   or ``**kwargs`` argument may be written with or without its stars;
# * a function that returns something has a ``Returns`` (or ``Yields``) section. It returns
#   something unless it is annotated ``-> None`` or, unannotated, its body has no
#   ``return <value>``. A generator function (or a context manager, whose wrapped function is
#   a generator) yields rather than returns: ``Yields`` or ``Returns`` is accepted for it.
# * classes are not checked here (only ``inspect.isfunction`` objects are): most public
#   classes are records (dataclasses, pydantic models, result types) whose constructor
#   arguments are their fields, and the codebase documents those under ``Attributes``, not
#   ``Parameters``; a class's ``__init__`` is not a public name of its own.
def _returns_something(func) -> bool:
    import ast
    import textwrap

    ann = inspect.signature(func).return_annotation
    if ann in (None, "None"):
        return False
    if ann is not inspect.Signature.empty:
        return True
    tree = ast.parse(textwrap.dedent(inspect.getsource(inspect.unwrap(func))))
    body = tree.body[0]
    nested = {
        id(n)
        for node in ast.walk(body)
        if node is not body and isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
        for n in ast.walk(node)
    }
    return any(
        isinstance(n, ast.Return) and n.value is not None and id(n) not in nested
        for n in ast.walk(body)
    )


def _signature_problems(func) -> list[str]:
    from numpydoc.docscrape import NumpyDocString

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parsed = NumpyDocString(inspect.getdoc(func) or "")
    documented = {
        n.strip().lstrip("*") for entry in parsed["Parameters"] for n in entry.name.split(",")
    }
    out = [
        f"parameter {p!r} not in Parameters"
        for p in inspect.signature(func).parameters
        if p not in ("self", "cls") and p not in documented
    ]
    yields = inspect.isgeneratorfunction(inspect.unwrap(func))
    if (yields or _returns_something(func)) and not (parsed["Returns"] or parsed["Yields"]):
        out.append("no Returns section")
    return out


def _public_functions():
    seen, out = set(), []
    for name, obj in public_names():
        if inspect.isfunction(obj) and id(obj) not in seen:
            seen.add(id(obj))
            out.append((name, obj))
    return out


def test_public_functions_document_parameters_and_returns():
    problems = {name: _signature_problems(f) for name, f in _public_functions()}
    assert not {name: p for name, p in problems.items() if p}


def test_the_signature_rule():
    def f(x, *args, **kwargs):
        """F.

        Parameters
        ----------
        x : float
            m.
        *args, **kwargs
            Passed on.

        Returns
        -------
        float
            m.
        """
        return x

    def g(x) -> None:
        """G."""

    def h():
        """H."""
        return 1

    assert not _signature_problems(f)
    assert _signature_problems(g) == ["parameter 'x' not in Parameters"]
    assert _signature_problems(h) == ["no Returns section"]
    assert len(_public_functions()) > 50
