# One place for the commands of README.md. Everything is installed from the package registries
# into .venv on first use, so both targets work on a fresh clone.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.deps-installed

.PHONY: demo test build setup lint rust-test py-test bench clean

# The main job: build, then simulate a shipped scene and show it.
demo: build
	$(PY) examples/rods.py

# Every test: formatting and lints, Rust tests, Python tests.
test: build lint rust-test py-test

setup: $(STAMP)
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip "maturin>=1.16,<2"
	touch $(STAMP)

# Incremental release build of the Rust extension into the virtual environment (editable: the
# Python sources are used in place), with the test dependencies.
build: setup
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release -q -E test

lint: setup
	cargo fmt --all --check
	cargo clippy --all-targets --release -- -D warnings
	$(VENV)/bin/ruff check python tests examples
	$(VENV)/bin/ruff format --check python tests examples

rust-test:
	cargo test --release -p previs-core

py-test: build
	$(VENV)/bin/pytest -q

# The workloads of BENCHMARKS.md; the peers' folder from PREVIS_PEERS_DIR (default ../shared/peers).
# BENCH_ARGS, e.g. "--peers --workloads paper --json out.json".
bench: build
	$(PY) bench/run.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) target
