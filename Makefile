# Quick start: `make demo` (the console on a simulated field) and `make test` (installs what the
# tests need, Debian's chromium included, and runs them). Both work from a clean clone.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench chromium clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $@

demo: $(STAMP)
	$(VENV)/bin/snake-console demo

# Debian's chromium for the browser tests (never a downloaded browser build).
chromium:
	@if command -v chromium >/dev/null 2>&1; then \
	  echo "chromium: $$(chromium --version 2>/dev/null)"; \
	elif [ "$$(id -u)" = 0 ]; then \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	    && echo "chromium: installed $$(chromium --version 2>/dev/null)" \
	    || echo "chromium: COULD NOT INSTALL Debian's chromium (apt-get failed): the browser tests will fail"; \
	else \
	  echo "chromium: NOT INSTALLED and not root: run 'sudo apt-get install chromium' (the browser tests will fail)"; \
	fi

lint: $(STAMP)
	$(PY) -m ruff check .

test: $(STAMP) chromium lint
	$(PY) -m pytest

bench: $(STAMP)
	$(PY) -m bench --json

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache *.egg-info
