# Two entry points for a fresh clone: `make demo` and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/spherofuse demo --out runs/demo --force

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks validation
	$(BIN)/pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_solid_step.py

clean:
	rm -rf runs .pytest_cache
