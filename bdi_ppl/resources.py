"""Where the package finds the thesis's study configs: ``experiments/*.toml`` of a source checkout, else the copy a
wheel ships as the data package ``bdi_ppl.experiments`` (read with :mod:`importlib.resources`). So a study runs by
name from anywhere: ``bdi-ppl run ch4_wall_complex_kappa --quick``.

>>> "ch4_wall_wide" in study_names()
True
>>> config_path("ch4_wall_wide").name
'ch4_wall_wide.toml'
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

__all__ = ["experiments_dir", "study_names", "config_path"]

_CHECKOUT = Path(__file__).resolve().parent.parent  # the repository root when running from a source checkout


def experiments_dir() -> Path:
    """The folder of the shipped study configs (the checkout's ``experiments/``, else the installed package data)."""
    own = _CHECKOUT / "experiments"
    if (_CHECKOUT / "pyproject.toml").is_file() and own.is_dir():
        return own
    try:
        shipped = importlib.resources.files("bdi_ppl.experiments")
    except ModuleNotFoundError:  # pragma: no cover - an install without its package data
        raise FileNotFoundError("the study configs are missing: neither a source checkout's experiments/ nor the "
                                "installed package data bdi_ppl.experiments was found; reinstall bdi_ppl") from None
    if isinstance(shipped, Path):
        return shipped
    # a data folder without __init__.py is a namespace package: files() is a MultiplexedPath, whose entries are
    # real paths (a wheel installs into a folder)
    entries = [Path(str(p)) for p in shipped.iterdir() if p.name.endswith(".toml")]
    if not entries:  # pragma: no cover - an install without its package data
        raise FileNotFoundError(f"the installed package data bdi_ppl.experiments ({shipped}) holds no study config")
    return entries[0].parent


def study_names() -> list[str]:
    """The names of the shipped study configs (``bdi-ppl run NAME``), sorted."""
    return sorted(p.stem for p in experiments_dir().glob("*.toml"))


def config_path(config: str | Path) -> Path:
    """``config`` as a path: an existing file as given, else the shipped study config of that name
    (``"ch4_wall_wide"`` or ``"ch4_wall_wide.toml"``).

    :raises FileNotFoundError: neither a file nor a shipped study name (the message lists the names).
    """
    path = Path(config)
    if path.exists():
        return path
    if path.parent == Path(".") and path.suffix in ("", ".toml"):
        shipped = experiments_dir() / f"{path.stem}.toml"
        if shipped.is_file():
            return shipped
    raise FileNotFoundError(f"config {config} does not exist (neither a file nor a shipped study name; the names "
                            f"are: {', '.join(study_names())})")
