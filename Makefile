# workbench — the two-command quick start: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo lint test install bench clean schema docs browser bytecode

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[pdf,test,dask]"
	touch $(STAMP)

install: $(STAMP)

# byte-compiled once here: a shell with PYTHONDONTWRITEBYTECODE set would otherwise compile
# the workbench's modules again in every process (0.3-0.5 s each; compileall skips current ones)
bytecode: $(STAMP)
	$(PY) -m compileall -q workbench

demo: $(STAMP) bytecode
	$(VENV)/bin/workbench run designs/flagship.toml --format both

# ruff (pyflakes, pycodestyle, isort, bugbear, pyupgrade; and the formatter's check) and the
# import rules of pyproject.toml's [tool.importlinter]
lint: $(STAMP)
	$(VENV)/bin/ruff check workbench tests benchmarks tools
	$(VENV)/bin/ruff format --check workbench tests benchmarks tools
	$(VENV)/bin/lint-imports

# what the report tests look through: headless Chromium and its driver (tests/report/
# test_browser.py) and poppler's pdftoppm (test_pdf_layout.py), Debian's packages, installed
# when missing (as root, or with sudo); Selenium comes with the test extra
browser: $(STAMP)
	@missing=""; \
	command -v chromium >/dev/null || missing="$$missing chromium"; \
	command -v chromedriver >/dev/null || missing="$$missing chromium-driver"; \
	command -v pdftoppm >/dev/null || missing="$$missing poppler-utils"; \
	if [ -n "$$missing" ]; then \
	  echo "installing$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq --no-install-recommends $$missing; \
	fi
	$(PY) -c "import selenium" 2>/dev/null || $(PY) -m pip install --quiet "selenium>=4.20"

test: $(STAMP) lint browser bytecode
	$(PY) -m pytest -q -n 2 --durations=15

# designs/schema.json and designs/README.md from the pydantic models (the tests fail when stale)
schema: $(STAMP)
	$(PY) -m workbench.pipeline._export designs

# the documentation site in build/docs/html: the gallery's reports first (every design in
# designs/, docs/_gallery.py), then Sphinx with every example notebook executed; -W: any
# warning fails the build
docs: $(STAMP)
	$(PY) -m pip install --quiet -e ".[docs]"
	rm -rf build/docs docs/api docs/examples
	@start=$$(date +%s); \
	OPENBLAS_NUM_THREADS=1 $(PY) docs/_gallery.py build/docs/extra/gallery && \
	OPENBLAS_NUM_THREADS=1 $(VENV)/bin/sphinx-build -W --keep-going -q -b html docs build/docs/html && \
	echo "site: build/docs/html/index.html (built in $$(( $$(date +%s) - start )) s)"

bench: $(STAMP)
	$(PY) -m pip install --quiet -e ".[bench]"
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) reports/ .pytest_cache .ruff_cache .import_linter_cache .grimp_cache build *.egg-info
