"""Sphinx configuration of the workbench's documentation site (``make docs``).

Sphinx with numpydoc (the docstrings are numpydoc), MyST-NB (the Markdown pages and the
example notebooks, executed at build time) and the PyData theme. The build is run with ``-W``:
any warning (a docstring numpydoc cannot parse, a broken link between pages, a notebook cell
that raises) fails it.

Generated at build time, never committed (``docs/.gitignore``):

* ``api/<room>.rst``: one page per room of the public namespace, listing exactly the room's
  ``__all__``; autosummary writes one page per name under ``api/generated/``;
* ``user_guide/schema.md``: the design-file schema reference, from the pydantic models
  (``workbench.pipeline._export.readme_text``, the same text as ``designs/README.md``);
* ``user_guide/kinds_table.md``: the registered controller kinds
  (``workbench.pipeline.all_kinds``);
* ``gallery.md``: the report gallery page (``docs/_gallery.py``);
* ``examples/*.ipynb``: copies of the notebooks in ``examples/`` (Sphinx reads sources only
  under ``docs/``).

``WORKBENCH_DOCS_EXECUTE=0`` builds without executing the notebooks (the fast check the test
suite runs); ``make docs`` executes every one.
"""

from __future__ import annotations

import importlib
import inspect
import os
import re
import shutil
import sys
import types
from pathlib import Path

HERE = Path(__file__).resolve().parent
# the repository (its examples/ and the workbench package); a copy of docs/ built elsewhere,
# as tests/test_docs.py does, names it in WORKBENCH_ROOT
ROOT = Path(os.environ.get("WORKBENCH_ROOT", HERE.parent)).resolve()
sys.path.insert(0, str(ROOT))

import workbench  # noqa: E402

project = "workbench"
author = "the workbench authors"
copyright = "the workbench authors, BSD-3-Clause"
release = version = workbench.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_nb",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"
exclude_patterns = ["_build", "**.ipynb_checkpoints"]
templates_path = ["_templates"]

# --------------------------------------------------------------------------- API reference
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"  # numpydoc's Parameters/Returns say the types
autodoc_preserve_defaults = True
numpydoc_show_class_members = False  # one page per public name; methods stay in the class page
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
add_module_names = False

# --------------------------------------------------------------------------- Markdown, notebooks
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
nb_execution_mode = "force" if os.environ.get("WORKBENCH_DOCS_EXECUTE", "1") != "0" else "off"
nb_execution_timeout = 900
nb_execution_raise_on_error = True  # a cell that raises fails the build
nb_execution_show_tb = True
nb_merge_streams = True

# --------------------------------------------------------------------------- HTML
html_theme = "pydata_sphinx_theme"
html_title = f"workbench {release}"
html_theme_options = {
    "navigation_depth": 2,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": [],
}
html_static_path = ["_static"]
html_css_files = ["workbench.css"]
# pages outside a section need no section navigation on the left
html_sidebars = {
    page: [] for page in ("index", "getting_started", "gallery", "architecture", "interfaces")
}
html_sidebars.update({f"{folder}/*": [] for folder in ("examples", "studies", "user_guide")})
# the gallery's run folders (docs/_gallery.py, run by `make docs` before this build) are copied
# into the site as they are, under gallery/
GALLERY = Path(os.environ.get("WORKBENCH_DOCS_GALLERY", ROOT / "build" / "docs" / "extra"))
html_extra_path = [str(GALLERY)] if (GALLERY / "gallery" / "manifest.json").exists() else []
html_copy_source = False
html_show_sourcelink = False

# the rooms of the public namespace, in the package's table-of-contents order
ROOMS = ["workbench", *(f"workbench.{s}" for s in workbench._SUBPACKAGES)]


def _kind(obj) -> str:
    if isinstance(obj, types.ModuleType):
        return "modules"
    if inspect.isclass(obj):
        return "classes"
    if callable(obj):
        return "functions"
    return "data"


_FIRST: dict[int, str] = {}  # id(object) -> the first public name that documents it
_PAGES: set[str] = set()  # the autosummary pages of this build (api/generated/<name>.rst)


def _api_page(room: str) -> str:
    """The reST page of one room: its docstring and an autosummary of its ``__all__``."""
    mod = importlib.import_module(room)
    title = f"``{room}``"
    lines = [title, "=" * len(title), "", f".. automodule:: {room}", "   :no-members:", ""]
    if room == "workbench":
        # the top level re-exports names documented on their room's page; list those links
        lines += ["Re-exported names", "-----------------", ""]
        for name in mod.__all__:
            obj = getattr(mod, name)
            if isinstance(obj, types.ModuleType):
                lines.append(f"* :mod:`{name} <{obj.__name__}>` — the room ``{obj.__name__}``")
            elif name in workbench._NAMES:
                sub, attr = workbench._NAMES[name]
                role = "class" if inspect.isclass(obj) else "func"
                lines.append(f"* ``workbench.{name}`` is :{role}:`workbench.{sub}.{attr}`")
            else:
                lines.append(f"* ``workbench.{name}`` = ``{obj!r}``")
        return "\n".join(lines) + "\n"
    groups: dict[str, list[str]] = {}
    elsewhere = []
    for name in mod.__all__:
        obj = getattr(mod, name)
        first = _FIRST.setdefault(id(obj), f"{room}.{name}")
        if first != f"{room}.{name}" and not isinstance(obj, (int, float, str, tuple)):
            elsewhere.append((name, first, obj))  # one object, one page: link to the first
        else:
            groups.setdefault(_kind(obj), []).append(name)
            _PAGES.add(f"{room}.{name}.rst")
    for kind in ("functions", "classes", "modules", "data"):
        if kind not in groups:
            continue
        head = kind.capitalize()
        lines += [head, "-" * len(head), "", f".. currentmodule:: {room}", ""]
        lines += [".. autosummary::", "   :toctree: generated", "   :nosignatures:", ""]
        lines += [f"   {name}" for name in groups[kind]]
        lines.append("")
    if elsewhere:
        lines += ["Also exported here", "------------------", ""]
        for name, first, obj in elsewhere:
            role = "class" if inspect.isclass(obj) else "func" if callable(obj) else "obj"
            lines.append(f"* ``{room}.{name}`` is :{role}:`{first}`, documented there")
        lines.append("")
    return "\n".join(lines)


def _kinds_table() -> str:
    from workbench.pipeline import all_kinds, get_kind

    rows = ["| kind | what it is | plant models | stages per variant |", "|---|---|---|---|"]
    for k in map(get_kind, all_kinds()):
        stages = ", ".join(f"`{st.name}`" for st in k.stages) or "—"
        plants = ", ".join(f"`{p}`" for p in k.plants)
        summary = k.summary.replace("|", "\\|")
        rows.append(f"| `{k.name}` | {summary} | {plants} | {stages} |")
    return "\n".join(rows) + "\n"


def _write_if_changed(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _generate(app, config=None) -> None:
    from workbench.pipeline._export import readme_text

    api = HERE / "api"
    for room in ROOMS:
        _write_if_changed(api / f"{room}.rst", _api_page(room))
    # a name no longer public leaves no stale page behind
    for page in (api / "generated").glob("*.rst"):
        if page.name not in _PAGES:
            page.unlink()
    toc = "\n".join(f"   {room}" for room in ROOMS)
    _write_if_changed(
        api / "index.rst",
        "API reference\n=============\n\n"
        "The public namespace only: ``workbench.__all__`` and each room's ``__all__``, one "
        "page per name, generated from the docstrings. Every name a room exports has a page; "
        "anything else (a module or name starting with ``_``) is internal.\n\n"
        f".. toctree::\n   :maxdepth: 1\n\n{toc}\n",
    )
    # the schema reference, shifted one heading level down under the guide's own title
    schema = readme_text().replace("# Design files", "# Design-file reference", 1)
    _write_if_changed(HERE / "user_guide" / "schema.md", schema)
    _write_if_changed(HERE / "user_guide" / "kinds_table.md", _kinds_table())
    sys.path.insert(0, str(HERE))
    import _gallery

    _write_if_changed(HERE / "gallery.md", _gallery.page(GALLERY / "gallery"))
    for nb in sorted((ROOT / "examples").glob("*.ipynb")):
        dest = HERE / "examples" / nb.name
        dest.parent.mkdir(exist_ok=True)
        if not dest.exists() or dest.read_bytes() != nb.read_bytes():
            shutil.copyfile(nb, dest)


# The docstrings write their maths in plain Unicode, where |x| is an absolute value, not a
# reST substitution (the project defines none): escape such bars outside ``literals``.
_BAR = re.compile(r"\|(?=[^\s|])|(?<=[^\s|])\|")


def _escape_bars(app, what, name, obj, options, lines) -> None:
    for i, line in enumerate(lines):
        stripped = line.strip()
        if "|" not in line or stripped == "|" or stripped.startswith(("| ", "+-", "+=")):
            continue  # grid tables and line blocks keep their bars
        parts = line.split("``")
        for j in range(0, len(parts), 2):  # the even parts are outside ``literals``
            parts[j] = _BAR.sub(r"\\|", parts[j])
        lines[i] = "``".join(parts)


def setup(app):
    # before Sphinx looks for its sources, so the generated pages are found on a fresh tree
    app.connect("config-inited", _generate, priority=100)
    app.connect("autodoc-process-docstring", _escape_bars, priority=100)
