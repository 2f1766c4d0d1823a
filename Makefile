# gridbench: `make reproduce` (the paper's tables and figures as HTML) and `make test`.
# Everything below bootstraps itself: the virtual environment, the pinned packages and the C++
# reference are (re)built when missing or out of date.
SHELL := bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := help
PY ?= python3.11
VENV := .venv
PYTHON := $(VENV)/bin/python
STAMP := $(VENV)/.installed
REF_STAMP := $(VENV)/.reference_cpu
REF_SOURCES := $(wildcard reference_cpu/*.cpp reference_cpu/*.hpp reference_cpu/CMakeLists.txt reference_cpu/pyproject.toml)

help:
	@echo "make reproduce   run configs/paper.toml and build its HTML report"
	@echo "make test        bootstrap and run the test suite"

$(STAMP): requirements.txt
	$(PY) -m venv $(VENV)
	$(PYTHON) -m pip install -q --upgrade pip
	$(PYTHON) -m pip install -q -r requirements.txt
	touch $@

# The C++ FILLOFFSETS reference, a nanobind extension built by scikit-build-core with CMake.
$(REF_STAMP): $(STAMP) $(REF_SOURCES)
	$(PYTHON) -m pip install -q --no-build-isolation --no-deps ./reference_cpu
	touch $@

bootstrap: $(REF_STAMP)

test: bootstrap
	$(PYTHON) -m pytest -q

test-all: bootstrap
	$(PYTHON) -m pytest -q -m ""

.PHONY: help bootstrap test test-all
