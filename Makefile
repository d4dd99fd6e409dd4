# The README's two commands: `make demo` and `make test`. Both create .venv if missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP_RUN := $(VENV)/.installed-run
STAMP_TEST := $(VENV)/.installed-test

.PHONY: demo test bench clean venv

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP_RUN): pyproject.toml | $(BIN)/python
	@echo "installing cooptrack and its dependencies into $(VENV) (about half a minute)"
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(STAMP_TEST): pyproject.toml | $(BIN)/python
	@echo "installing cooptrack with its test extras into $(VENV) (about half a minute)"
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@ $(STAMP_RUN)

venv: $(STAMP_TEST)

demo: $(STAMP_RUN)
	$(BIN)/cooptrack run --duration 100 --speedup 2 --out results/demo

test: $(STAMP_TEST)
	$(BIN)/python -m pytest -q

bench: $(STAMP_RUN)
	$(BIN)/python bench/run_bench.py

clean:
	rm -rf $(VENV) build *.egg-info
