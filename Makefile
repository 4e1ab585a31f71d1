# The two set-up commands: `make run` (the full stack with the dashboard) and `make test`.
# Both create .venv and install the project on first use, so they work from a fresh clone.

VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
ARGS ?=

.PHONY: run test lint format bench browser zenohd clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/brooks up $(ARGS)

test: $(STAMP) browser zenohd
	$(PY) -m ruff check .
	$(PY) -m pytest $(ARGS)

browser:
	@bash scripts/install-chromium.sh

# zenohd from crates.io, built once per machine (about 9-15 minutes on 2 cores), then cached.
# Without cargo the router tests skip, except under CI=true, where the build must succeed.
zenohd:
	@bash scripts/install-zenohd.sh >/dev/null || [ "$$CI" != "true" ]

lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

format: $(STAMP)
	$(PY) -m ruff format .
	$(PY) -m ruff check --fix .

bench: $(STAMP)
	for b in bench/bench_*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache
