# The two commands a user needs: `make run` and `make test`. Both build .venv from scratch.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-all bench figures clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# setuptools warns (UserWarning) about every editable install; nothing to act on
	PYTHONWARNINGS=ignore::UserWarning $(BIN)/pip install --quiet -e ".[test]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/python launch_fad.py --scenario paper --duration 10

# The pure tests on both cores, then the graph tests alone (a graph on the wall clock must
# not share the CPU with other tests); `slow` ones only in test-all (docs/testing.md).
# One BLAS thread per worker: two workers with two threads each ran the eigenvalue-heavy
# tests 4-7x slower than one worker alone.
ONE_THREAD := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
test: $(STAMP)
	$(ONE_THREAD) $(BIN)/python -m pytest -m "not graph and not slow" -n 2
	$(BIN)/python -m pytest -m "graph and not slow"

test-all: $(STAMP)
	$(ONE_THREAD) $(BIN)/python -m pytest -m "not graph" -n 2
	$(BIN)/python -m pytest -m graph

$(VENV)/.bench: $(STAMP)
	PYTHONWARNINGS=ignore::UserWarning $(BIN)/pip install --quiet -e ".[test,bench]"
	touch $(VENV)/.bench

bench: $(VENV)/.bench
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python bench/run_all.py

figures: $(STAMP)
	$(BIN)/fad-analysis figures --out figures

clean:
	rm -rf $(VENV) .pytest_cache
