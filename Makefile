# Two commands on a fresh machine with Python 3.11: `make run` and `make test`.
PYTHON ?= python3.11
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
STAMP  := $(VENV)/.installed
PYTEST := $(PY) -m pytest
CELL   ?= cell1
PORT   ?= 8000
OBJECTS ?= 3
MODEL  ?= fsg
GUI    ?=

.PHONY: venv run test test-slow lint bench models data clean

$(STAMP): pyproject.toml scripts/install_runtime.sh
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) on PATH (set PYTHON=...)"; exit 1; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	# torch 2.13.0 (CPU build) first, pinned, so nothing pulls a CUDA build.
	$(PIP) install -q torch==2.13.0
	# the runtime: the same script as the Dockerfile's builder stage (no torch)
	PIP=$(PIP) bash scripts/install_runtime.sh -q --editable
	# then training and test tools on top
	$(PIP) install -q -e '.[train,dev]'
	touch $(STAMP)

venv: $(STAMP)

# the simulated cell + its pick loop; `make run OBJECTS=5 MODEL=ggcnn2-rgbd GUI=1`; Ctrl-C stops it
run: $(STAMP)
	$(PY) -m fsg.cli demo --cell $(CELL) --port $(PORT) --objects $(OBJECTS) --model $(MODEL) $(if $(GUI),--gui,)

# the layer contracts first (pyproject.toml [tool.importlinter], docs/architecture.md), then the suite
test: $(STAMP)
	$(VENV)/bin/lint-imports --no-cache
	$(PYTEST) -q -x --durations=15

test-slow: $(STAMP)
	$(PYTEST) -q -m slow

lint: $(STAMP)
	$(VENV)/bin/ruff check shared services tools tests
	$(VENV)/bin/lint-imports --no-cache

bench: $(STAMP)
	# a small unseen-object test split for the int8 accuracy check (seeded, resumable)
	$(PY) -m fsg.cli data generate --out data/bench-test --split test --scenes 40 --seed 2
	$(PY) -m fsg.cli bench all --reduced --data data/bench-test --out bench-results

data: $(STAMP)
	$(PY) -m fsg.cli data generate --out data/train --split train --scenes 2000 --seed 1
	$(PY) -m fsg.cli data generate --out data/test --split test --scenes 500 --seed 2

models: $(STAMP)
	bash scripts/make_models.sh

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
