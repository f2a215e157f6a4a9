# epifold: two commands, `make run` and `make test`, from nothing but Python >= 3.11 and make.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
EXAMPLE ?= examples/default.toml
OUT    ?= outputs/default

.PHONY: run test bench docs clean venv

$(BIN)/python:
	$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "epifold needs Python >= 3.11"'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.run-installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.test-installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $@ $(VENV)/.run-installed

venv: $(VENV)/.run-installed

run: $(VENV)/.run-installed
	$(BIN)/epifold run $(EXAMPLE) --out $(OUT) --overwrite
	@echo "Open $(OUT)/series.pvd (or series.xdmf, final.vtu) in ParaView; pictures: $(OUT)/pictures/"

test: $(VENV)/.test-installed
	$(BIN)/python -m pytest -q

# Benchmarks are scripts, not tests (minutes; tables go to bench/results/).
bench: $(VENV)/.test-installed
	$(BIN)/python bench/bench_engine.py
	$(BIN)/python bench/bench_linear_solvers.py
	$(BIN)/python bench/bilayer_convergence.py
	$(BIN)/python bench/bench_contact.py

docs: $(VENV)/.run-installed
	$(BIN)/python -m epifold.config.docs > docs/scenario.md

clean:
	rm -rf $(VENV) outputs .pytest_cache
