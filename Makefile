# Set-up and the two entry points a new user needs: `make demo` (the main job) and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
STAMP := $(VENV)/.installed

.PHONY: setup demo test lint typecheck imports unit clean

# System libraries: Open3D needs libusb-1.0 and libGL; installed only when missing (Debian/Ubuntu).
setup: $(STAMP)
$(STAMP): pyproject.toml
	@bash scripts/system-deps.sh
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	# The CPU build first, so the project's torch range is already satisfied and no CUDA build is fetched.
	$(PIP) install -q "torch==2.13.0"
	$(PIP) install -q -e ".[dev,fast,distributed,view]"
	@touch $(STAMP)

demo: setup
	$(VENV)/bin/adqn demo

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: setup
	$(VENV)/bin/mypy

# The layering of the packages (.importlinter): hardware <- calibration <- adqn <- server, no cycles.
imports: setup
	$(VENV)/bin/lint-imports --no-cache

unit: setup
	OMP_NUM_THREADS=2 $(VENV)/bin/pytest -q

test: lint typecheck imports unit

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
