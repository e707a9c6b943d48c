# Two entry points for a fresh clone: `make demo` and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test browser lint bench clean

$(STAMP): pyproject.toml
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	$(BIN)/spherofuse precompile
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

test: $(STAMP) browser
	$(BIN)/ruff check src tests benchmarks validation
	$(BIN)/pytest -q

# The browser tests (tests/viz/test_viz_browser.py) open the report in headless Chromium.  Where it is missing
# and we are root on a machine with apt-get (this project's machines and CI), this installs Debian's chromium
# package, saying so first; SPHEROFUSE_NO_BROWSER_INSTALL=1 forbids it (the browser tests are then skipped).
BROWSERS := chromium chromium-browser google-chrome google-chrome-stable
browser:
	@for b in $(BROWSERS); do command -v $$b >/dev/null 2>&1 && exit 0; done; \
	if [ -n "$$SPHEROFUSE_NO_BROWSER_INSTALL" ]; then \
	  echo "make test: no Chromium and SPHEROFUSE_NO_BROWSER_INSTALL is set: the browser tests will be skipped"; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	  echo "make test: installing Debian's chromium package for the browser tests" \
	       "(apt-get install chromium, a few minutes; SPHEROFUSE_NO_BROWSER_INSTALL=1 skips this)"; \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends chromium >/dev/null 2>&1 || \
	  { DEBIAN_FRONTEND=noninteractive apt-get update -q >/dev/null 2>&1 && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends chromium >/dev/null; } || \
	  echo "make test: apt-get install chromium failed: the browser tests will be skipped"; \
	else \
	  echo "make test: no Chromium (and not root with apt-get to install it): the browser tests will be skipped"; \
	fi

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_solid_step.py

clean:
	rm -rf runs .pytest_cache
