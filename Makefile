# Two entry points: `make demo` and `make test`. Each does its own set-up.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: install demo test bench mutation clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[viz,test]'
	touch $(STAMP)

demo: install
	$(BIN)/rgbd-mcl demo

test: install
	$(BIN)/python -m pytest -q

# Quick versions of every README figure (each writes JSON under results/bench/), then one table.
bench: install
	$(BIN)/python benchmarks/bench_all.py

# Mutation testing of the filter core and the readers (see [tool.mutmut] in pyproject.toml); one module:
# make mutation MUTANTS='rgbd_mcl.mcl.recovery*'
MUTANTS ?=
mutation: install
	$(BIN)/python -m pip install -q 'mutmut>=3.3'
	$(BIN)/mutmut run --max-children 2 $(MUTANTS)
	$(BIN)/mutmut results

clean:
	rm -rf $(VENV) results .cache build mutants src/*.egg-info
