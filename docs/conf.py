"""Sphinx configuration of the rotsim documentation.

Build from the repository root (warnings are errors, so a broken reference, a bad docstring or
a failing notebook fails the build)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html

The notebooks in ``notebooks/`` are copied into the git-ignored ``docs/notebooks/`` at build time
and executed there by myst-nb; they read the shared data folder through ``ROTSIM_DATA`` (default
``../shared/data`` beside the checkout, as the tests use). ``ROTSIM_DOCS_EXECUTE=off`` builds the
pages without executing the notebooks (a quick check of the text and the API pages).
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
REPO = DOCS.parent
sys.path.insert(0, str(REPO))

# the environment the notebooks run in (their kernels inherit it): the shared data folder, and
# matplotlib's inline backend, headless like Agg but drawing each cell's figures into the page
# (Agg, which .ci/run sets for the tests, would leave the pages without figures)
os.environ.setdefault("ROTSIM_DATA", str(REPO.parent / "shared" / "data"))
os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"

# the executed notebooks: a generated copy of ../notebooks (never edited here)
_NOTEBOOKS = DOCS / "notebooks"
shutil.rmtree(_NOTEBOOKS, ignore_errors=True)
_NOTEBOOKS.mkdir()
for _nb in sorted((REPO / "notebooks").glob("*.ipynb")):
    shutil.copy2(_nb, _NOTEBOOKS / _nb.name)

project = "rotsim"
author = "rotsim contributors"
copyright = "rotsim contributors, MIT licence"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "myst_nb",
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "**.ipynb_checkpoints", "README.md"]

html_theme = "pydata_sphinx_theme"
html_title = "rotsim"
html_theme_options = {"navigation_depth": 3, "show_toc_level": 2}

# MyST: $...$ maths, ::: fences, heading anchors for [text](page.md#anchor) links
myst_enable_extensions = ["dollarmath", "amsmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# myst-nb: every notebook is executed at each build and an error fails it
nb_execution_mode = os.environ.get("ROTSIM_DOCS_EXECUTE", "force")
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

# API reference: docs/api.md names the packages (the one list); a recursive autosummary finds
# every public module in them, so a module added or moved is picked up without an edit here.
# The generated pages go to the git-ignored docs/api/.
autosummary_generate = True
autosummary_imported_members = False
autosummary_ignore_module_all = True
autodoc_default_options = {
    "members": True,
    "undoc-members": True,
    "member-order": "bysource",
    "ignore-module-all": True,
}
autodoc_typehints = "none"
autodoc_mock_imports: list[str] = []
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()

# cross-references: the project's own names must resolve, the third-party ones are not checked
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(jax|jnp|numpy|np|xarray|xr|pandas|pd|scipy|equinox|eqx|optimistix|optx)(\..*)?"),
    (r"py:.*", r"(jaxtyping|typing|typing_extensions|collections|pathlib|dask|emcee|h5py)(\..*)?"),
    (r"py:.*", r"(matplotlib|skimage|tqdm|pyarrow|concurrent|multiprocessing|os|io)(\..*)?"),
    (r"py:.*", r"(Array|ArrayLike|Float|Int|Bool|Shaped|PRNGKeyArray|Key|Path|PathLike)"),
    (r"py:.*", r"(Callable|Iterable|Iterator|Mapping|Sequence|Any|Literal|Self|ndarray)"),
    (r"py:.*", r"(DataFrame|Dataset|DataArray|Module|Figure|Axes|Client)"),
    (r"py:.*", r"(int|float|str|bool|bytes|dict|list|tuple|set|None|object|type)"),
    # a dataclass field's default in a summary line, named without its module
    (r"py:class", r"FigureStyle"),
]
