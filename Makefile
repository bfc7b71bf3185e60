# The whole set-up on a fresh machine that has only python3.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
BASE   := $(VENV)/.installed-base

.PHONY: demo test test-all lint clean clean-cache

# Serial, also under `make -j`: the two install stamps write into one .venv (the tests
# run on pytest-xdist workers, not on make's jobs)
.NOTPARALLEL:

# The package's bytecode, written once before the tests: the tests start about a hundred
# `v2xsafety` processes, and with PYTHONDONTWRITEBYTECODE set each would compile the
# package's sources again (about 0.15 CPU-s each); compileall only redoes changed files.
BYTECODE = $(BIN)/python -m compileall -q -j 0 src >/dev/null

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# the package alone (what the demo needs); the tests install it with their extras in one
# pass (one build of the package, one resolve: about 5 s less than two passes)
$(BASE): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e .
	touch $(BASE)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(BASE) $(STAMP)

## make demo: install into .venv and reproduce the paper's two cases into results/paper
demo: $(BASE)
	$(BIN)/v2xsafety reproduce --out results/paper

## make lint: ruff over the sources, tests, benchmarks and tools
lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks tools

## make test: lint, then the default tier (every command, law, delivery model, the paper's
## findings and the bit-identity promises; tests/conftest.py names what is left out), on
## one pytest-xdist worker per core
test: lint
	$(BYTECODE)
	$(BIN)/python -m pytest -q -m "not slow" -n auto

## make test-all: lint, then every test, the slow tier (kills, Dask, pseudo-terminals,
## subprocess compiles, long property tests) included; this is what CI runs
test-all: lint
	$(BYTECODE)
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) results .pytest_cache .ruff_cache

## make clean-cache: drop v2xsafety's compiled kernels (never needed for correctness: the
## cache directory is keyed by a digest of every source file, src/v2xsafety/_cache.py; this
## only frees the space of old source trees' directories)
clean-cache: $(BASE)
	$(BIN)/python -c "from v2xsafety._cache import clear; print(*clear(), sep='\\n')"
