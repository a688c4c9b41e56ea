"""Imports that only the simulator needs, behind one clear error.

The boat's install (``pip install explorer-usv``) has no matplotlib and no tqdm; the simulator's
plots and progress bars come with the ``sim`` extra. Everything under ``sitl/`` that needs them
gets them here, so that a missing extra says which extra to install instead of a bare
``ModuleNotFoundError`` from deep inside a run.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any

SIM_EXTRA_INSTALL = "pip install 'explorer-usv[sim]'"


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message names the extra that brings it."""


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` or raise :class:`MissingExtraError` naming the ``sim`` extra.

    Parameters
    ----------
    module : str
        Dotted module name, e.g. ``"matplotlib"``.
    purpose : str
        What it is needed for, for the message ("plots", "progress bars").
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(
            f"{purpose} need the '{module.split('.')[0]}' package of the 'sim' extra, "
            f"which is not installed: {SIM_EXTRA_INSTALL}"
        ) from exc


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend (files only, no display)."""
    mpl = require("matplotlib", "plots")
    mpl.use("Agg")
    return require("matplotlib.pyplot", "plots")


def tqdm(*args: Any, **kwargs: Any) -> Any:
    """``tqdm.tqdm(*args, **kwargs)``: a progress bar (pass ``disable=True`` to hide it)."""
    return require("tqdm", "progress bars").tqdm(*args, **kwargs)
