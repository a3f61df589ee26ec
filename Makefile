# The two commands of the README. Each sets itself up on a fresh Debian machine.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
GL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libosmesa6
STAMP := $(VENV)/.installed
DEV_STAMP := $(VENV)/.installed-dev

.PHONY: serve test setup setup-dev system-deps browser-deps lint clean

system-deps:
	@bash scripts/system-deps $(GL_PACKAGES)

# Debian's Chromium for the playground's browser tests (Playwright drives /usr/bin/chromium).
browser-deps:
	@bash scripts/system-deps chromium fonts-dejavu-core

$(VENV)/bin/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# The service needs only the package; the tests add the dev extra (pytest, Ray, Playwright, ...).
$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -e .
	@touch $(STAMP)

$(DEV_STAMP): pyproject.toml | $(VENV)/bin/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(STAMP) $(DEV_STAMP)

setup: system-deps $(STAMP)

setup-dev: system-deps browser-deps $(DEV_STAMP)

serve: setup
	$(BIN)/facet serve --host 127.0.0.1 --port $${PORT:-8000}

# The GL suites run twice: on EGL (the whole suite), then on OSMesa.
GL_SUITES := tests/gpu tests/test_golden.py

test: setup-dev
	$(BIN)/ruff check app tests scripts scripts/gpu-check
	$(BIN)/mypy app
	$(BIN)/lint-imports
	FACET_GL_BACKEND=egl $(BIN)/python -m pytest -q
	FACET_GL_BACKEND=osmesa $(BIN)/python -m pytest -q $(GL_SUITES)

lint: setup-dev
	$(BIN)/ruff check app tests scripts scripts/gpu-check
	$(BIN)/mypy app
	$(BIN)/lint-imports

clean:
	rm -rf $(VENV) build dist *.egg-info
