# The two commands of the README. Each creates the virtual environment when it is missing
# (or older than pyproject.toml), so a fresh clone needs nothing else.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: serve test lint bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

serve: $(STAMP)
	$(VENV)/bin/millcert serve

test: $(STAMP)
	$(PY) -m pytest -q

# the habits written down: ruff (lint and format) and mypy, as CI runs them
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

$(VENV)/.bench: $(STAMP)
	$(PY) -m pip install -q -e '.[test,bench]'
	touch $@

bench: $(VENV)/.bench
	$(PY) bench/formats.py
	$(PY) bench/dropcutter.py
	$(PY) bench/checking.py
	$(PY) bench/load.py

clean:
	rm -rf $(VENV) out
