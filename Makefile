# Two commands for a newcomer: `make demo` and `make test`. Both create .venv when it is
# missing and install the package with its test extra first.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.glassfrac-installed

.PHONY: demo test bench gallery clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/glassfrac demo -o demo-output

test: $(STAMP)
	$(PY) -m pytest

gallery: $(STAMP)
	$(PY) docs/gallery.py

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

clean:
	rm -rf demo-output .pytest_cache build *.egg-info
