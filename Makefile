# Quick start: `make run` (main job) and `make test` (whole suite). Both set up .venv when missing.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test test-fast bench design clean browser

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(PY) -m cosim run scenarios/stab_runaway.toml

# The browser tests open the HTML reports in Debian's headless Chromium; install it when missing.
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian's chromium for the report tests"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; }

# The whole suite (what CI runs), on every core (pytest-xdist; tests that share an expensive
# fixture run on one worker: tests/conftest.py). TEST_WORKERS=0 runs it in one process.
TEST_WORKERS ?= auto
test: $(STAMP) browser
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup

# Before every commit: everything not marked slow (long flights, real nights and campaigns, the
# explain ladder, the report browser); what it leaves out runs in `make test` and CI.
test-fast: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup -m "not slow"

bench: $(STAMP)
	$(PY) -m cosim bench --json reports/bench.json

design: $(STAMP)
	$(PY) -m cosim design --out reports/design.json

clean:
	rm -rf $(VENV) reports/runs reports/*.json
