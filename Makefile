# slipkit: `make demo`, `make test`, `make lint`, `make bench`. Each creates .venv when missing,
# installing the exact versions in requirements.lock (`make lock` rewrites it from pyproject.toml).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock
# The package list lives once, in pyproject.toml's [tool.setuptools] packages.
PACKAGES := $(shell $(PYTHON) -c "import tomllib; print(*tomllib.load(open('pyproject.toml', 'rb'))['tool']['setuptools']['packages'])")

.PHONY: demo test lint bench lock clean

# pip's install report (JSON) -> a constraints file: one `name==version` per line, pip's own first.
define WRITE_LOCK
import json, sys
from importlib.metadata import version
report = json.load(open(sys.argv[1]))
pins = sorted(f"{p['metadata']['name']}=={p['metadata']['version']}" for p in report['install'] if not p.get('is_direct'))
header = ['# Exact versions `make` installs (a pip constraints file). Rewrite with `make lock`.', f'pip=={version("pip")}']
open(sys.argv[2], 'w').write('\n'.join(header + pins) + '\n')
endef
export WRITE_LOCK

# PIP_CONSTRAINT pins the build backend (setuptools) as well as what is installed.
$(STAMP): pyproject.toml $(LOCK)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	PIP_CONSTRAINT=$(LOCK) $(BIN)/python -m pip install --quiet "pip==$$(sed -n 's/^pip==//p' $(LOCK))"
	PIP_CONSTRAINT=$(LOCK) $(BIN)/python -m pip install --quiet -e ".[test,lint,train,cloud,cluster]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m slipkit.demo

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check $(PACKAGES) tests bench
	$(BIN)/ruff format --check $(PACKAGES) tests bench
	$(BIN)/lint-imports
	$(BIN)/mypy --strict $(addprefix -p ,$(PACKAGES) bench)

bench: $(STAMP)
	$(BIN)/python -m bench.run_all

# Resolve pyproject.toml's dependencies afresh (newest allowed versions) into requirements.lock.
lock:
	$(PYTHON) -m pip install --quiet --dry-run --ignore-installed --report /tmp/slipkit-lock.json -e ".[test,lint,train,cloud,cluster]"
	$(PYTHON) -c "$$WRITE_LOCK" /tmp/slipkit-lock.json $(LOCK)

clean:
	rm -rf $(VENV) demo-out .pytest_cache .mypy_cache .ruff_cache .import_linter_cache
