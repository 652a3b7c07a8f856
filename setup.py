"""What goes into the wheel besides ``pyproject.toml``'s metadata: the library, the figure scripts and the thesis's
study configs. The repo keeps ``experiments/`` and ``paper_figures/`` at its top level; the wheel ships the configs as
the data package ``bdi_ppl.experiments`` (found with ``importlib.resources``, :func:`bdi_ppl.resources.experiments`)
and the figure scripts as the package ``paper_figures``. ``studies/`` (the run folders) is never shipped."""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["bdi_ppl", "bdi_ppl.*", "paper_figures", "paper_figures.*"]),
              "bdi_ppl.experiments"],
    package_dir={"bdi_ppl.experiments": "experiments"},
    package_data={"bdi_ppl.experiments": ["*.toml"]},
)
