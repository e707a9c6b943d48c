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

# The default doublet, then its surfaces, morphology, plots, video and report page (runs/demo/report.html).
DEMO := runs/demo
demo: $(STAMP)
	$(BIN)/spherofuse demo --out $(DEMO) --force
	$(BIN)/spherofuse mesh $(DEMO) --force
	$(BIN)/spherofuse analyze $(DEMO) --every 5 --force
	$(BIN)/spherofuse plot $(DEMO) --force
	$(BIN)/spherofuse render $(DEMO) --no-png --size 960x540 --force
	$(BIN)/spherofuse report $(DEMO) --force
	@echo "results in $(DEMO)/ -- open $(DEMO)/report.html"

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks validation
	$(BIN)/pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_solid_step.py

clean:
	rm -rf runs .pytest_cache
