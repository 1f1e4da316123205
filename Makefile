# Every target creates .venv and installs the project into it when needed,
# so a fresh machine needs nothing but python3 >= 3.11.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= run
# One BLAS thread per process: the tests run two workers on two cores, and threaded BLAS on small
# matrices oversubscribes the machine (measured: 80000x34 A.T @ A took 1.7 s threaded, 5 ms not).
export OPENBLAS_NUM_THREADS ?= 1
export OMP_NUM_THREADS ?= 1
export MKL_NUM_THREADS ?= 1

.PHONY: reproduce quick test test-all falsify bench lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

reproduce: $(STAMP)
	MPLBACKEND=Agg $(BIN)/flexreshape reproduce --out $(OUT)

quick: $(STAMP)
	MPLBACKEND=Agg $(BIN)/flexreshape reproduce --quick --out $(OUT)-quick

test: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -n 2 --dist loadgroup -q -m "not extended"

# Everything, including the tests marked extended; run before an issue is resolved.
test-all: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m pytest -n 2 --dist loadgroup -q

# The falsification harness (tests/falsify) at FALSIFY_SCALE times its make-test size, with a fresh
# random seed, and a table of what it tried (cases per function, the closest call).
FALSIFY_SCALE ?= 40
falsify: $(STAMP)
	rm -rf .falsify-log
	FLEXRESHAPE_FALSIFY_SCALE=$(FALSIFY_SCALE) FLEXRESHAPE_FALSIFY_LOG=$(CURDIR)/.falsify-log \
		MPLBACKEND=Agg $(BIN)/python -m pytest -n 2 --dist loadgroup -q tests/falsify
	$(BIN)/python tests/falsify/summary.py .falsify-log

bench: $(STAMP)
	MPLBACKEND=Agg $(BIN)/python -m benchmarks

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

# Headless Chromium for tests/report/test_report_browser.py (skipped without it), then that test.
.PHONY: browser
browser: $(STAMP)
	command -v chromium >/dev/null 2>&1 || { SUDO=$$(test "$$(id -u)" -eq 0 || echo sudo); \
		$$SUDO apt-get update && $$SUDO apt-get install -y chromium; }
	MPLBACKEND=Agg $(BIN)/python -m pytest -q tests/report/test_report_browser.py -rs

clean:
	rm -rf $(VENV) run run-quick .pytest_cache
