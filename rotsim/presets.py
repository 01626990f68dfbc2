"""The named sites' data files (``rotsim/data/sites/<name>.toml``), read without building
anything: the default radar's factories (:func:`rotsim.beam.default_beam`,
:func:`rotsim.signal.default_noise`, :func:`rotsim.signal.default_range_law`) read the default
site from here, and :mod:`rotsim.site` builds sites from the same files.
"""

from __future__ import annotations

import functools
import tomllib
from importlib import resources
from typing import Any

#: The site every simulation uses unless told otherwise.
DEFAULT_SITE = "awr1843-figure"
#: The site of the paper's own campaign: Table 2's scenes (``table2:<case>``, ``rotsim
#: table3``) stand on it unless told otherwise.
PAPER_SITE = "paper"
#: The named sites shipped with rotsim.
SITE_NAMES = ("awr1843-figure", "table1", "paper", "receiver")


@functools.cache
def site_document(name: str) -> dict[str, Any]:
    """The parsed TOML of the named site (its ``[site]`` table and whatever else it holds)."""
    if name not in SITE_NAMES:
        raise ValueError(f"unknown site {name!r}: expected one of {', '.join(SITE_NAMES)}")
    text = resources.files("rotsim").joinpath(f"data/sites/{name}.toml").read_text()
    return tomllib.loads(text)


def site_value(name: str, key: str) -> Any:
    """One key of the named site's ``[site]`` table."""
    return site_document(name)["site"][key]
