# One place for the commands of README.md. Everything is installed from the package registries
# into .venv on first use, so both targets work on a fresh clone.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.deps-installed

.PHONY: demo test build setup lint typecheck rust-test py-test browsers figures bench clean

# The main job: build, simulate a shipped scene (the paper's colliding rods: trajectory in
# runs/rod-rod.gsd, summary printed), then show it live in the browser view (Ctrl-C to stop).
DEMO_SCENE ?= scenes/paper/rod-rod.toml
demo: build
	$(VENV)/bin/previs run $(DEMO_SCENE) --out runs
	$(VENV)/bin/previs view $(DEMO_SCENE)

# Every test: formatting and lints, types, Rust tests, Python tests (in random order, warnings as
# errors: see pyproject.toml).
test: build lint typecheck rust-test py-test

setup: $(STAMP)
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip "maturin>=1.16,<2"
	touch $(STAMP)

# Incremental release build of the Rust extension into the virtual environment (editable: the
# Python sources are used in place), with the test dependencies and the view, sweep and ray extras.
build: setup
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release -q -E test,view,geometry,sweep,ray

# The view's tests drive Debian's Chromium (Playwright cannot download browsers here) and OVITO
# renders through Vulkan (libvulkan1, mesa's software drivers). Installed only when missing;
# as root, or through sudo. If this fails, the view tests fail (they never skip).
BROWSER_PKGS := chromium libvulkan1 mesa-vulkan-drivers
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
browsers:
	@if command -v chromium >/dev/null && /sbin/ldconfig -p | grep -q libvulkan.so.1; then :; else \
	  echo "installing $(BROWSER_PKGS) (apt-get)"; \
	  $(SUDO) apt-get update -q && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q $(BROWSER_PKGS); \
	fi

lint: setup
	cargo fmt --all --check
	cargo clippy --all-targets --release -- -D warnings
	RUSTDOCFLAGS="-D warnings" cargo doc --no-deps -p previs-core --all-features --document-private-items
	$(VENV)/bin/ruff check python tests examples scripts docs bench
	$(VENV)/bin/ruff format --check python tests examples scripts docs bench

# The package ships py.typed: mypy over python/previs (settings in pyproject.toml).
typecheck: build
	$(VENV)/bin/mypy

rust-test:
	cargo test --release -p previs-core

py-test: build browsers
	$(VENV)/bin/pytest -q

# The paper's Figures 1-3, reproduced in docs/figures/ (ray-traced; about a minute each here).
figures: build
	$(VENV)/bin/python docs/figures/make_figures.py

# The workloads of docs/benchmarks.md on previs alone (the correctness gate, then the table).
# BENCH_ARGS, e.g. "--workloads paper --json out.json", or "--peers DIR" to run the peers beside.
bench: build
	$(PY) bench/run.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) target
