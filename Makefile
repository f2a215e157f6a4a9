# morphofold: two commands, `make run` and `make test`, from a fresh Debian 12 machine.
# 1. install/install-system-packages.sh: the Debian packages of install/debian-packages.txt
#    (the FEniCSx stack: DOLFINx 0.5.2, gmsh, PETSc, OpenMPI), only those missing;
#    the Dockerfile runs the same script.
# 2. a venv from Debian's own interpreter with --system-site-packages (so dolfinx, petsc4py,
#    gmsh and mpi4py are importable), PyPI packages pinned by install/constraints.txt.
SYSTEM_PYTHON ?= /usr/bin/python3
VENV   ?= .venv
BIN    := $(VENV)/bin
PIP    := $(BIN)/python -m pip install --quiet -c install/constraints.txt
DEMO   ?= default
OUT    ?= outputs/$(DEMO)

.PHONY: run test bench bench-demos docs clean venv system check-stack

system:
	@bash install/install-system-packages.sh

$(BIN)/python: | system
	@$(SYSTEM_PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "morphofold needs Python >= 3.11"'
	$(SYSTEM_PYTHON) -m venv --system-site-packages $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=23.1"

$(VENV)/.run-installed: pyproject.toml install/constraints.txt | $(BIN)/python
	$(PIP) -e .
	touch $@

$(VENV)/.test-installed: pyproject.toml install/constraints.txt | $(BIN)/python
	$(PIP) -e ".[test]"
	touch $@ $(VENV)/.run-installed

venv: system $(VENV)/.run-installed

check-stack: system
	@$(BIN)/python install/check_stack.py

run: system $(VENV)/.run-installed
	@$(BIN)/python install/check_stack.py
	$(BIN)/morphofold demo $(DEMO) --out $(OUT)
	@echo "Open $(OUT)/series.pvd (or series.xdmf, final.vtu) in ParaView; pictures: $(OUT)/pictures/"

test: system $(VENV)/.test-installed
	@$(BIN)/python install/check_stack.py
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

# Benchmarks are scripts, not tests (minutes; tables go to bench/results/).
bench: system $(VENV)/.test-installed
	$(BIN)/python bench/bench_engine.py
	$(BIN)/python bench/bench_linear_solvers.py
	$(BIN)/python bench/bilayer_convergence.py
	$(BIN)/python bench/bench_contact.py

# Every demo at its full setting, with its wall time (bench/results/demos.md); minutes.
bench-demos: system $(VENV)/.run-installed
	$(BIN)/python bench/run_demos.py

docs: $(VENV)/.run-installed
	$(BIN)/python -m morphofold.config.docs > docs/scenario.md

clean:
	rm -rf $(VENV) outputs .pytest_cache
