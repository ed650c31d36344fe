"""Robot and world MJCF files (data only), with one helper to find them inside the installed package."""

from __future__ import annotations

from pathlib import Path

_ROOT = Path(__file__).resolve().parent


def model_path(relative: str) -> Path:
    """Absolute path of a model file given relative to this package, e.g. ``model_path("nao/nao.xml")``."""
    path = _ROOT / relative
    if not path.is_file():
        raise FileNotFoundError(f"no model file {relative!r} under {_ROOT}")
    return path
