# `make demo` and `make test` each set up .venv (if missing) and then run.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# Everything is installed by uv (5-10 s here against pip's 90 s, the same versions). torch==2.13.0, the CPU build,
# comes from pip's own find-links (PIP_FIND_LINKS or `pip config get global.find-links`: on this machine the CPU
# wheel lies there), installed by uv without an index so that it can never be PyPI's CUDA build; where pip has no
# such folder, or it holds no torch 2.13.0, pip installs torch. UV=0 uses pip for everything.
UV     ?= 1
ifeq ($(UV),1)
PIP_REST = $(PY) -m uv pip install -q --python $(PY)
define INSTALL_TORCH
	$(PY) -m pip install -q -c constraints.txt uv
	links="$${PIP_FIND_LINKS:-$$($(PY) -m pip config get global.find-links 2>/dev/null)}"; \
	  flags=""; for l in $$links; do flags="$$flags --find-links $$l"; done; \
	  { [ -n "$$flags" ] && $(PY) -m uv pip install -q --python $(PY) --no-index --no-deps $$flags \
	      -c constraints.txt torch==2.13.0; } || $(PY) -m pip install -q -c constraints.txt torch==2.13.0
endef
else
PIP_REST = $(PY) -m pip install -q
define INSTALL_TORCH
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt torch==2.13.0
endef
endif
export MUJOCO_GL ?= egl

.PHONY: demo test lint bench clean setup docs

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@./.ci/system-deps.sh
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(INSTALL_TORCH)
	$(PIP_REST) -c constraints.txt -e ".[dev,teleop]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/bdi-ppl demo --out runs/demo

# one pytest-xdist worker per core (each single-threaded: tests/conftest.py); NPROC=0 runs in one process, no workers.
# Python may write its bytecode caches here even where the environment says not to (PYTHONDONTWRITEBYTECODE): the
# suite starts dozens of interpreters (workers, the CLI, study pools), and without the caches each one compiles every
# module it imports (torch, pyro, ...) from source again
NPROC ?= auto
test: $(STAMP)
	PYTHONDONTWRITEBYTECODE= $(PY) -m pytest -q -n $(NPROC)

lint: $(STAMP)
	$(VENV)/bin/ruff check bdi_ppl tests paper_figures benchmarks

bench: $(STAMP)
	$(PY) benchmarks/mhgp_fit.py

DOCS_STAMP := $(VENV)/.docs-installed

$(DOCS_STAMP): $(STAMP)
	$(PIP_REST) -c constraints.txt -e ".[docs]"
	touch $(DOCS_STAMP)

# the results and method pages are generated from studies/ and the registry, then the site is built offline,
# warnings as errors, the tutorials executed
docs: $(DOCS_STAMP)
	$(PY) -m paper_figures.method_pages --out docs/methods
	$(PY) -m paper_figures.results --out docs/results --readme README.md
	$(PY) -m sphinx -b html -W --keep-going -q docs docs/_build/html

clean:
	rm -rf $(VENV) runs .pytest_cache docs/_build
