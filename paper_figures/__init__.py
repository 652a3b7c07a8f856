"""One script per thesis figure; :func:`draw_all` draws every figure that applies to a run folder."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["draw_all", "FIGURES"]

#: figures per loop: module names in this package
FIGURES = {"disturbance": ["fig4_7", "fig4_5", "fig4_6"], "onpolicy": ["fig3_5", "fig3_3", "fig3_4"]}


def draw_all(run_folder: str | Path, out: str | Path | None = None) -> list[Path]:
    """Draw the figures of ``run_folder``'s loop into ``out`` (default ``RUN_FOLDER/figures``)."""
    import importlib

    folder = Path(run_folder)
    cfg_path = folder / "config.json"
    if not cfg_path.exists():
        raise FileNotFoundError(f"run_folder {folder} is not a run folder (no config.json)")
    loop = json.loads(cfg_path.read_text())["loop"]
    out_dir = Path(out) if out is not None else folder / "figures"
    paths = []
    for name in FIGURES[loop]:
        mod = importlib.import_module(f"paper_figures.{name}")
        data = mod.main(argparse.Namespace(run_folder=str(folder), out=str(out_dir / f"{name}.png")))
        paths.append(Path(data["path"]))
    return paths
