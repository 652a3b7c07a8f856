# `make demo` and `make test` each set up .venv (if missing) and then run.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# torch comes from pip (it takes this machine's CPU build of torch 2.13.0 from disk; uv would download a CUDA build).
# The rest, which the installed torch already satisfies, is installed by uv: 5 s here against pip's 60 s, the same
# versions. UV=0 uses pip for everything.
UV     ?= 1
ifeq ($(UV),1)
PIP_REST = $(PY) -m pip install -q -c constraints.txt uv && $(PY) -m uv pip install -q --python $(PY)
else
PIP_REST = $(PY) -m pip install -q
endif
export MUJOCO_GL ?= egl

.PHONY: demo test lint bench clean setup docs

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@./.ci/system-deps.sh
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt torch==2.13.0
	$(PIP_REST) -c constraints.txt -e ".[dev,teleop]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/bdi-ppl demo --out runs/demo

# one pytest-xdist worker per core (each single-threaded: tests/conftest.py); NPROC=0 runs in one process, no workers
NPROC ?= auto
test: $(STAMP)
	$(PY) -m pytest -q -n $(NPROC)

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
