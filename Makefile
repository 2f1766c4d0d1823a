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
INTEL_STAMP := $(VENV)/.intel_opencl
REF_SOURCES := $(wildcard reference_cpu/*.cpp reference_cpu/*.hpp reference_cpu/CMakeLists.txt reference_cpu/pyproject.toml)

ARTEFACTS := table1 table2 figure1 figure3 figure4 figure5 accuracy

help:
	@echo "make reproduce   run configs/paper.toml and build its HTML report (times: docs/RESULTS.md)"
	@echo "make test        bootstrap, lint (ruff, mypy) and run the test suite"
	@echo "make smoke       the same artefacts at CI scale (configs/smoke.toml, a few minutes)"
	@echo "make report      rebuild the latest run's report from its results (no OpenCL needed)"
	@echo "make table1 ... figure5   one artefact of configs/paper.toml, then the report"
	@echo "make accuracy    error of each intersection/traversal/overlap variant against float64, and its cost"
	@echo "make scale       a scan from 1 M to 128 M triangles: build, memory and speed per size (configs/scale.toml)"
	@echo "make reproduce DEVICES=pocl,intel   the same on both CPU implementations, one report with both"
	@echo "make gpu         configs/paper.toml on a GPU's OpenCL driver (GPU_DEVICE, GPU_CONFIG), into gpu-out/"
	@echo "make gpu-bundle  the wheels a bare GPU image lacks (GPU_PYTHON=3.12), into gpu-bundle/; there: bash .ci/gpu-run"

# --no-compile: modules are byte-compiled when first imported, not every module of every package
# at install (most of them are never imported by a run).
$(STAMP): requirements.txt
	$(PY) -m venv $(VENV)
	$(PYTHON) -m pip install -q --upgrade pip
	$(PYTHON) -m pip install -q --no-compile -r requirements.txt
	touch $@

# The C++ FILLOFFSETS reference, a nanobind extension built by scikit-build-core with CMake.
$(REF_STAMP): $(STAMP) $(REF_SOURCES)
	$(PYTHON) -m pip install -q --no-build-isolation --no-deps ./reference_cpu
	touch $@

# Intel's OpenCL CPU runtime, optional: PoCL stays the default and the Intel tests skip without it.
$(INTEL_STAMP): $(STAMP) requirements-intel.txt
	$(PYTHON) -m pip install -q -r requirements-intel.txt || \
	  echo "make: Intel's OpenCL CPU runtime did not install (see above); PoCL only, the Intel tests skip"
	touch $@

bootstrap: $(REF_STAMP) $(INTEL_STAMP)

# A run prints its folder last; the report is built from exactly that run.
define run_and_report
	run_dir=$$($(PYTHON) -m harness run $(1) $(2) | tail -n 1); \
	$(PYTHON) -m harness report "$$run_dir"
endef

# DEVICES=pocl,intel: one run per device and one report with both side by side (default: PoCL).
DEVICES ?=
reproduce: bootstrap
	$(call run_and_report,configs/paper.toml,$(if $(DEVICES),--device $(DEVICES),))

# The paper's config on a GPU's OpenCL driver, results and report in gpu-out/ (.ci/gpu-run says more).
gpu: bootstrap
	BUNDLE= PYTHON=$(PYTHON) bash .ci/gpu-run

# For a GPU machine without a package registry: the wheels its image lacks, for its interpreter
# (harness.bundle), within what may travel there with the working tree; fails if they do not fit.
GPU_PYTHON ?= 3.12
GPU_GLIBC ?= 2.28
gpu-bundle: $(STAMP)
	$(PYTHON) -m harness bundle --python $(GPU_PYTHON) --glibc $(GPU_GLIBC) --out gpu-bundle

smoke: bootstrap
	$(call run_and_report,configs/smoke.toml,)

# Opt-in, not part of reproduce: the stand-in sizes are generated and cached on the first run.
scale: bootstrap
	$(call run_and_report,configs/scale.toml,)

report: bootstrap
	$(PYTHON) -m harness report

$(ARTEFACTS): bootstrap
	$(call run_and_report,configs/paper.toml,--only $@)

# The linter, the formatter's check and the type checker (configured in pyproject.toml); they need
# the pinned packages only, not the C++ reference or Intel's runtime.
lint: $(STAMP)
	$(PYTHON) -m ruff check harness tests
	$(PYTHON) -m ruff format --check harness tests
	$(PYTHON) -m mypy

# pytest-xdist: one worker per core (TEST_JOBS=0: in one process), a test file per worker at a time (its module fixtures built
# once); a cold kernel cache makes the suite mostly PoCL compiles, which run one per core.
# checked: the bootstrap and lint, whose C++ build, Intel's install and lint are single-threaded and
# independent, so they run side by side.
TEST_JOBS ?= auto
checked:
	$(MAKE) --no-print-directory -j3 --output-sync=target bootstrap lint

test: checked
	$(PYTHON) -m pytest -q -n $(TEST_JOBS) --dist loadfile

test-all: checked
	$(PYTHON) -m pytest -q -n $(TEST_JOBS) --dist loadfile -m ""

.PHONY: help bootstrap lint checked test test-all reproduce smoke scale report gpu gpu-bundle $(ARTEFACTS)

# Performance tracking (harness.perf). perf-check: the smoke config compared with the committed
# results/baseline/ (deterministic regressions fail; timings from another testbed are shown, not
# judged) and appended to results/history.jsonl. perf-baseline: refresh the baseline on purpose
# and commit results/baseline/. perf-ab: revisions A and B (default HEAD and the working tree) timed
# interleaved in one job, the only fair timing comparison on a shared machine.
PERF_CONFIG ?= configs/smoke.toml
A ?= HEAD
B ?= WORKTREE
ROUNDS ?= 3

perf-check: bootstrap
	start=$$(date +%s); \
	run_dir=$$($(PYTHON) -m harness run $(PERF_CONFIG) | tail -n 1); \
	$(PYTHON) -m harness history append "$$run_dir"; \
	$(PYTHON) -m harness compare results/baseline "$$run_dir"; \
	echo "perf-check: $$(( $$(date +%s) - start )) s"

perf-baseline: bootstrap
	run_dir=$$($(PYTHON) -m harness run $(PERF_CONFIG) | tail -n 1); \
	$(PYTHON) -m harness history append "$$run_dir"; \
	$(PYTHON) -m harness baseline "$$run_dir"; \
	echo "results/baseline/ is now $$run_dir; commit it (git add results/baseline)"

perf-ab: bootstrap
	$(PYTHON) -m harness ab --a $(A) --b $(B) --config $(PERF_CONFIG) --rounds $(ROUNDS)

.PHONY: perf-check perf-baseline perf-ab
