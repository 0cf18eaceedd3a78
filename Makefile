# workbench — the two-command quick start: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo lint test install bench clean schema

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[pdf,test,dask]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/workbench run designs/flagship.toml --format both

# ruff (pyflakes, pycodestyle, isort, bugbear, pyupgrade; and the formatter's check) and the
# import rules of pyproject.toml's [tool.importlinter]
lint: $(STAMP)
	$(VENV)/bin/ruff check workbench tests benchmarks
	$(VENV)/bin/ruff format --check workbench tests benchmarks
	$(VENV)/bin/lint-imports

test: $(STAMP) lint
	$(PY) -m pytest -q -n 2 --durations=15

# designs/schema.json and designs/README.md from the pydantic models (the tests fail when stale)
schema: $(STAMP)
	$(PY) -m workbench.pipeline._export designs

bench: $(STAMP)
	$(PY) -m pip install --quiet -e ".[bench]"
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) reports/ .pytest_cache .ruff_cache .import_linter_cache .grimp_cache build *.egg-info
