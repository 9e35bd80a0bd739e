# The two commands a user needs: `make run` and `make test`. Both build .venv from scratch.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test test-all bench figures clean

AMENT := package.xml fad_ros/ament/fad $(wildcard fad_ros/ament/lib/*)

$(STAMP): pyproject.toml $(AMENT)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# setuptools warns (UserWarning) about every editable install; nothing to act on
	PYTHONWARNINGS=ignore::UserWarning $(BIN)/pip install --quiet -e ".[test]"
	# an editable install leaves out the data files `ros2 run fad NODE` needs
	$(BIN)/python fad_ros/ament/install.py
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/python launch_fad.py --scenario paper --duration 10

# Most tests on both cores (a file's tests on one worker, so that its module fixtures run
# once), then the `wall` ones alone: a graph on the wall clock must not share the CPU with
# other tests. `slow` ones only in test-all (docs/testing.md).
# One BLAS thread per process: two workers with two threads each ran the eigenvalue-heavy
# tests 4-7x slower than one worker alone (the runner gives its nodes one thread too).
ONE_THREAD := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
test: $(STAMP)
	$(ONE_THREAD) $(BIN)/python -m pytest -m "not wall and not slow" -n 2 --dist loadfile
	$(ONE_THREAD) $(BIN)/python -m pytest -m "wall and not slow"

# the run page's check in a real browser (tests/test_report_page.py) needs Debian's chromium
CHROMIUM := /usr/bin/chromium
$(CHROMIUM):
	apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium

test-all: $(STAMP) $(CHROMIUM)
	FAD_FUZZ=random $(ONE_THREAD) $(BIN)/python -m pytest -m "not wall" -n 2 --dist loadfile
	FAD_FUZZ=random $(ONE_THREAD) $(BIN)/python -m pytest -m wall

$(VENV)/.bench: $(STAMP)
	PYTHONWARNINGS=ignore::UserWarning $(BIN)/pip install --quiet -e ".[test,bench]"
	touch $(VENV)/.bench

bench: $(VENV)/.bench
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python bench/run_all.py

figures: $(STAMP)
	$(BIN)/fad-analysis figures --out figures

clean:
	rm -rf $(VENV) .pytest_cache
