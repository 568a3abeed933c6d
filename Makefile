# The two commands of the README. Each creates the virtual environment when it is missing
# (or older than pyproject.toml), so a fresh clone needs nothing else.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: serve test bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

serve: $(STAMP)
	$(VENV)/bin/millcert serve

test: $(STAMP)
	$(PY) -m pytest -q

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
