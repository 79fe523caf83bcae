# Two entry points for a fresh machine (both create .venv on first use):
#   make demo   - the main job: design reports and figures of the built-in rigs, into out/
#   make test   - lint, type check and the test suite
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
OUT ?= out

.PHONY: demo test test-fast lint pytest notebooks clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/wdopt demo --out $(OUT)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

# --durations shows the slowest tests in every run, so a test that grows slow is seen.
pytest: $(STAMP)
	$(VENV)/bin/pytest -n 2 -q --durations=15

# Everything but the study smoke runs (marked slow), for a quick loop while editing.
test-fast: $(STAMP)
	$(VENV)/bin/pytest -n 2 -q --durations=15 -m "not slow"

test: lint pytest

# Execute notebooks/*.ipynb in place at full size (outputs kept, for committing); the test suite
# re-runs them at smoke size (tests/test_notebooks.py).
notebooks: $(STAMP)
	$(PY) notebooks/execute.py

clean:
	rm -rf $(OUT) .pytest_cache .mypy_cache .ruff_cache
