"""The suite runs the package's own warnings as errors (pyproject.toml ``filterwarnings``; issue 37): a warning
attributed to ``bdi_ppl``, ``paper_figures`` or ``benchmarks`` fails the test that raised it, while a third-party
warning is left to its own filters."""

from __future__ import annotations

import warnings

import pytest


@pytest.mark.parametrize("module", ["bdi_ppl", "bdi_ppl.models.nets", "paper_figures.fig4_6", "benchmarks.mhgp_fit"])
@pytest.mark.parametrize("category", [UserWarning, RuntimeWarning, DeprecationWarning])
def test_a_warning_of_the_package_is_an_error(module, category):
    with pytest.raises(category, match="raised from the package"):
        warnings.warn_explicit("raised from the package", category, f"{module.replace('.', '/')}.py", 1, module=module)


def test_a_third_party_warning_is_not_made_an_error():
    with pytest.warns(UserWarning, match="from elsewhere"):  # recorded, not raised
        warnings.warn_explicit("from elsewhere", UserWarning, "numpy/core.py", 1, module="numpy.core")


def test_a_numpy_warning_in_package_code_is_attributed_to_the_package():
    """NumPy's RuntimeWarning of an operation in bdi_ppl code is attributed to that code's module (the frame's
    ``__name__``), so the error filter catches it: here 0/0 evaluated as if on a line of ``bdi_ppl.report``."""
    import numpy as np

    import bdi_ppl.report as report

    code = compile("np.float64(0.0) / np.float64(0.0)", report.__file__, "eval")
    with pytest.raises(RuntimeWarning, match="invalid value encountered"):
        eval(code, {"np": np, "__name__": "bdi_ppl.report"})
