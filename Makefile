# surfanim: `make demo` runs the whole pipeline on the built-in studio; `make test` runs the suite.
# Both create the virtual environment and install what they need (system packages included).

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= out/demo

.PHONY: demo test test-fast lint bench system-deps clean

$(BIN)/.installed: pyproject.toml
	bash scripts/system-deps.sh
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[all,test]'
	# Compile the path search's numba kernels now (~20 s), not in the demo's first solve.
	$(BIN)/surfanim warm
	touch $@

system-deps:
	bash scripts/system-deps.sh

demo: $(BIN)/.installed
	$(BIN)/surfanim demo -o $(OUT)

# The whole suite, after the linters: ruff (rules in pyproject.toml), ruff's formatter, mypy.
test: lint
	$(BIN)/python -m pytest

# Everything but the end-to-end tests marked slow (the demo): a quick check while working.
test-fast: lint
	$(BIN)/python -m pytest -m "not slow"

lint: $(BIN)/.installed
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy

bench: $(BIN)/.installed
	$(BIN)/python -m pip install --quiet -e '.[all,bench]'
	$(BIN)/python benchmarks/bench_ingest.py
	$(BIN)/python benchmarks/bench_render.py
	$(BIN)/python benchmarks/bench_studio.py
	$(BIN)/python benchmarks/bench_graph.py
	$(BIN)/python benchmarks/bench_blend.py
	$(BIN)/python benchmarks/bench_synthesis.py
	$(BIN)/python benchmarks/bench_parametric.py
	$(BIN)/python benchmarks/bench_appearance.py

clean:
	rm -rf $(VENV) out .pytest_cache
