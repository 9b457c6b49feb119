# Every target creates .venv (python -m venv + pip) when it is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
RUN ?= runs/evaluate
TEST_WORKERS ?= auto   # pytest-xdist processes (auto = one per core)

.PHONY: install test evaluate bench lint format train

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet "torch==2.13.0"
	$(BIN)/pip install --quiet -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

test: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(BIN)/python -m pytest -q -n $(TEST_WORKERS) --durations=15

evaluate: $(STAMP)
	$(BIN)/python scripts/evaluate.py hydra.run.dir=$(RUN)

bench: $(STAMP)
	$(BIN)/python scripts/bench.py hydra.run.dir=runs/bench

train: $(STAMP)
	$(BIN)/python scripts/train.py

lint: $(STAMP)
	$(BIN)/ruff check src tests scripts
	$(BIN)/ruff format --check src tests scripts

format: $(STAMP)
	$(BIN)/ruff format src tests scripts
	$(BIN)/ruff check --fix src tests scripts
