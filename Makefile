# stadnet-keras: `make test` and `make demo` install what they need first.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export TF_CPP_MIN_LOG_LEVEL ?= 2

comma := ,
EXTRAS := mediapipe,dev,notebooks,export,formats
LOCK := requirements.lock

.PHONY: install lock test test-multi-worker test-cluster slurm test-latest demo train-chalearn train-praxis notebooks bench lint clean

# Every install goes through the committed lock (pip constraints): make test, make demo
# and CI get exactly the versions the suite passed with.
$(STAMP): setup.cfg pyproject.toml setup.py $(LOCK)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -c $(LOCK) pip setuptools wheel
	$(PY) -m pip install -c $(LOCK) -e ".[$(EXTRAS)]"
	touch $(STAMP)

install: $(STAMP)

# The suite runs in parallel (pytest-xdist), one process per core up to TEST_WORKERS; each test
# file stays in one process (its module fixtures are built once). TEST_WORKERS=0 runs serially.
# The two-worker training test (tests/training/test_multi_worker.py, about 80 s of CPU)
# runs on its own: make test-multi-worker.
TEST_WORKERS ?= 4
test: $(STAMP)
	$(PY) -m pytest -q -m "not multi_worker" $(if $(filter 0,$(TEST_WORKERS)),,-n auto --maxprocesses=$(TEST_WORKERS) --dist loadfile) tests

test-multi-worker: $(STAMP)
	$(PY) -m pytest -q -m multi_worker tests/training/test_multi_worker.py

# The Slurm recipe (tools/slurm) on a one-node Slurm cluster that the tests start on this machine
# (tests/cluster/, marker `cluster`; root). `make test` runs them too where Slurm is installed (CI:
# .ci/run installs it) and skips them, saying why, where it is not. `make slurm` installs Debian's
# packages when they are missing (root; 3.8 MB, ~5 s).
SLURM_PACKAGES := slurm-wlm munge
slurm:
	@command -v slurmctld > /dev/null || { if [ "$$(id -u)" = 0 ]; then apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $(SLURM_PACKAGES) > /dev/null; \
		else echo "make slurm: not root; install $(SLURM_PACKAGES) (Debian) for the cluster tests"; fi; }

test-cluster: $(STAMP) slurm
	$(PY) -m pytest -q -rs -m cluster tests/cluster

demo: $(STAMP)
	$(VENV)/bin/stadnet demo --out demo_output

DATA ?=
POSE ?=
SPLIT ?= paper
RUN ?= runs

train-chalearn: $(STAMP)
	$(VENV)/bin/stadnet paper chalearn --data "$(DATA)" --pose "$(POSE)" --split "$(SPLIT)" --out "$(RUN)/chalearn"

train-praxis: $(STAMP)
	$(VENV)/bin/stadnet paper praxis --data "$(DATA)" --out "$(RUN)/praxis"

# The executed notebooks (with their outputs) are written to $(NOTEBOOK_OUT), which git ignores.
NOTEBOOK_OUT ?= notebooks/executed
notebooks: $(STAMP)
	STADNET_NOTEBOOK_OUT="$(abspath $(NOTEBOOK_OUT))" $(PY) -m pytest -q tests/test_notebooks.py
	@echo "executed notebooks, with their outputs (open them in Jupyter):"
	@ls -1 "$(NOTEBOOK_OUT)"/*.ipynb

BENCH_ARGS ?=
bench: $(STAMP)
	$(PY) -m stadnet_keras.cli bench $(BENCH_ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check stadnet_keras tests benchmarks

# Re-resolve the lock from setup.cfg's ranges for Python 3.11 on x86-64 Linux (uv from PyPI).
lock:
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q "uv>=0.5,<1"
	$(VENV)/bin/uv pip compile setup.cfg $(foreach extra,$(subst $(comma), ,$(EXTRAS)),--extra $(extra)) \
		--python-version 3.11 --python-platform x86_64-unknown-linux-gnu --no-header --annotation-style line \
		-c tools/lock-constraints.txt -o $(LOCK)

# Drift found early: the suite in fresh venvs with the newest versions the ranges allow,
# then with the upper bounds lifted.  Not part of CI; logs in .venv-latest*/pytest.log.
test-latest:
	bash tools/test_latest.sh

clean:
	rm -rf build dist *.egg-info demo_output .pytest_cache stadnet_keras/_weights notebooks/executed
