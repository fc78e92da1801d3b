# bayeshead: two commands do everything on a fresh machine.
#   make demo   set up .venv, then run the main job on the shipped synthetic corpus
#   make test   set up .venv, then run the whole test suite
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
# CPU build of torch, installed before the rest so nothing pulls a CUDA build.
TORCH_SPEC ?= torch==2.13.0
STAMP  := $(VENV)/.installed-$(shell cat pyproject.toml | cksum | cut -d' ' -f1)
PYTEST_ARGS ?=
# make test runs the suite in this many pytest-xdist workers, whole files to a worker
# (module fixtures are built once); 1 runs it in one process
TEST_WORKERS ?= 2
DEMO_OUT ?= demo_output
DOCS_OUT ?= build/docs/html
SPHINXOPTS ?=

.PHONY: setup demo test test-fast bench docs clean help

help:
	@echo "make demo   - set up .venv and run the demo on the shipped synthetic corpus"
	@echo "make test   - set up .venv and run the whole test suite"
	@echo "make bench  - run the benchmark suite"
	@echo "make docs   - build the HTML documentation into $(DOCS_OUT) (executes the notebooks)"

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet --disable-pip-version-check "$(TORCH_SPEC)"
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ".[dev]"
	rm -f $(VENV)/.installed-*
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	$(BIN)/bayeshead demo -o $(DEMO_OUT) --force

# the mediapipe 0.10.21 wheel whose Apache-2.0 weights the shipped face model is built from:
# tests/test_video_bundle.py rebuilds the bundle from it and checks the bytes
MP_WHEELS := $(VENV)/wheels
$(MP_WHEELS)/.mediapipe-0.10.21: | $(BIN)/python
	$(BIN)/python -m pip download --quiet --disable-pip-version-check --no-deps -d $(MP_WHEELS) "mediapipe==0.10.21"
	touch $@

test: setup $(MP_WHEELS)/.mediapipe-0.10.21
	BAYESHEAD_MEDIAPIPE_WHEEL=$(MP_WHEELS) $(BIN)/python -m pytest --durations=20 $(if $(filter-out 1,$(TEST_WORKERS)),-n $(TEST_WORKERS) --dist loadfile) $(PYTEST_ARGS)

test-fast: setup
	$(BIN)/python -m pytest -m "not slow" $(PYTEST_ARGS)

bench: setup
	$(BIN)/python benchmarks/run.py
	$(BIN)/python benchmarks/bench_video.py --output benchmarks
	$(BIN)/python benchmarks/bench_live.py --output benchmarks

# The source directory is the repository root (docs/conf.py says why); warnings are errors.
docs: setup
	$(BIN)/sphinx-build -W --keep-going -c docs -b html $(SPHINXOPTS) . $(DOCS_OUT)
	@echo "documentation: $(DOCS_OUT)/index.html"

clean:
	rm -rf $(VENV) $(DEMO_OUT) .pytest_cache build *.egg-info
