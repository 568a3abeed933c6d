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

# the report page's 3D viewer: three.js bundled by esbuild (web/package-lock.json pins both;
# no install script runs); the app serves the bundle itself
VIEWER := api/static/build/viewer.js
$(VIEWER): web/package.json web/package-lock.json web/src/viewer.js
	@command -v npm >/dev/null || { echo "npm (Node.js 18 or newer) builds the 3D viewer: apt-get install nodejs npm" >&2; exit 1; }
	npm ci --prefix web --ignore-scripts --no-audit --no-fund --loglevel=error
	npm run --prefix web --silent build

# the numeric kernels compiled into numba's cache once per machine and kernel version (a few
# minutes on a new machine): no server start and no test waits on a compiler
KERNELS := $(VENV)/.kernels
$(KERNELS): $(STAMP) $(wildcard service/geometry/kernels/*.py) cad/kinds.py
	$(VENV)/bin/millcert prepare
	touch $@

serve: $(STAMP) $(VIEWER) $(KERNELS)
	$(VENV)/bin/millcert serve

# on every core: one pytest worker per core, the tests of a shared server or baseline on the
# same one (--dist loadgroup); `$(PY) -m pytest -m "not slow"` for a quick loop in one process
test: $(STAMP) $(VIEWER) $(KERNELS)
	$(PY) -m pytest -q -n auto --dist loadgroup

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
	$(PY) bench/cmm.py
	$(PY) bench/tools.py
	$(PY) bench/tool_drop.py
	$(PY) bench/load.py
	$(PY) bench/scale.py

clean:
	rm -rf $(VENV) out web/node_modules api/static/build
