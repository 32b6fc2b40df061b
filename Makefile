# The two commands of the README: `make demo` and `make test`. Both set themselves up.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.stamp-install
DEMO_LOG := fixtures/hand_nexus.csv

# The exact versions `make` installs (runtime, extras, dev tools, pip and the build tools): refreshed
# only by `make lock`, deliberately, followed by the whole suite (README, "Development").
LOCK   := requirements.lock
PIP    := $(BIN)/python -m pip install --quiet --constraint $(LOCK)

.PHONY: demo test lint lock lock-check warmup bench soak fuzz fixtures golden figures clean

$(STAMP): setup.cfg pyproject.toml $(LOCK)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(PIP) --upgrade pip setuptools wheel
	# No build isolation: the project is built with the locked setuptools and wheel, not the newest.
	$(PIP) --no-build-isolation -e '.[dev,plots,cluster]'
	$(BIN)/python tools/lock.py check $(LOCK)
	touch $(STAMP)

# Compile the numba kernels once, now, so that the first command does not (docs/performance.md);
# again whenever a kernel's source changes (numba's cache would be stale: the first run compiles).
WARM    := $(VENV)/.stamp-warm
KERNELS := $(wildcard mirrorkit/kernels/*.py)
$(WARM): $(STAMP) $(KERNELS)
	$(BIN)/mirrorkit warmup
	touch $(WARM)

# Every installed distribution at its locked version (the set-up runs it; `make lock-check` again).
lock-check: $(STAMP)
	$(BIN)/python tools/lock.py check $(LOCK)

# A new lock: a fresh virtualenv with the newest releases that setup.cfg's ranges allow, every extra.
# Then `make clean test bench`, and commit requirements.lock only if all of it passes.
LOCK_VENV := out/lock-venv
lock:
	rm -rf $(LOCK_VENV)
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --quiet --upgrade pip setuptools wheel
	$(LOCK_VENV)/bin/python -m pip install --quiet --no-build-isolation -e '.[dev,plots,cluster,bench]'
	$(LOCK_VENV)/bin/python tools/lock.py write $(LOCK)
	rm -rf $(LOCK_VENV)
	@echo "make lock: $(LOCK) rewritten; now run 'make clean test bench' before committing it"

DEMO_SELECT := --subject Hand
DEMO_CONFIG := fixtures/demo.toml
# The advice (docs/cli.md): the whole reach fails, verify-limits says what passes, and it does.
# tests/test_advice.py checks that DEMO_ADVISED is what the failing run advises.
DEMO_TOO_MUCH := --scale 1
DEMO_ADVISED := --scale 0.47
README_FIGURE := joint_velocity.svg

demo: $(STAMP) $(WARM)
	mkdir -p out/demo
	$(BIN)/mirrorkit info $(DEMO_LOG) $(DEMO_SELECT)
	$(BIN)/mirrorkit upsample $(DEMO_LOG) $(DEMO_SELECT) --config $(DEMO_CONFIG) -o out/demo/hand_1khz.csv --force
	$(BIN)/mirrorkit verify-limits $(DEMO_LOG) $(DEMO_SELECT) --config $(DEMO_CONFIG) --force \
	    --report out/demo/report.json --markdown out/demo/report.md --joints-out out/demo/joints.csv \
	    --plots out/demo/figures
	$(BIN)/mirrorkit render $(DEMO_LOG) $(DEMO_SELECT) --config $(DEMO_CONFIG) --force -o out/demo/demo.rrd
	$(BIN)/mirrorkit verify-limits $(DEMO_LOG) $(DEMO_SELECT) --config $(DEMO_CONFIG) $(DEMO_TOO_MUCH) \
	    --force --markdown out/demo/advice.md || test $$? -eq 1
	$(BIN)/mirrorkit verify-limits $(DEMO_LOG) $(DEMO_SELECT) --config $(DEMO_CONFIG) $(DEMO_ADVISED)

# ruff, then mypy, then the layer contract of .importlinter (import-linter: the stages import only
# the stages below them, docs/architecture.md). Each linter runs whatever another reported, and
# `make test` runs the tests whatever lint said: one message never hides the state of the rest.
# Each fails at its end if anything failed.
lint: $(STAMP) $(WARM)
	@failed=0; \
	$(BIN)/ruff check mirrorkit tests fixtures tools || failed=1; \
	$(BIN)/ruff format --check mirrorkit tests fixtures tools || failed=1; \
	$(BIN)/mypy mirrorkit || failed=1; \
	$(BIN)/lint-imports --no-cache || failed=1; \
	exit $$failed

test: $(STAMP) $(WARM)
	@lint=0; $(MAKE) --no-print-directory lint || lint=1; \
	$(BIN)/python -m pytest -q tests --ignore=tests/bench; tests=$$?; \
	if [ $$lint -ne 0 ]; then echo "make test: lint failed (its messages are above the tests)" >&2; fi; \
	if [ $$tests -ne 0 ]; then echo "make test: the tests failed (exit $$tests)" >&2; fi; \
	[ $$lint -eq 0 ] && [ $$tests -eq 0 ]

# The numba kernels compiled into their cache (`mirrorkit warmup`).
warmup: $(STAMP)
	$(BIN)/mirrorkit warmup

bench: $(STAMP) $(WARM)
	mkdir -p out
	$(PIP) --no-build-isolation -e '.[dev,plots,cluster,bench]'
	$(BIN)/python -m pytest -q -s tests/bench 2>&1 | tee out/bench.txt

# The soaks at full size (tests/bench/test_soak_*.py; `make bench` runs them small): 10^6 random
# logs through the up-sampler, 30,000 through the joint motion and 30,000 seeds (the Panda's
# 10,000) through the motion with its torques recomputed, in 2 worker processes, and 90 failing
# logs through the advice, each printed command run in full (~1 h 10 min).
SOAK_UPSAMPLE_LOGS ?= 1000000
SOAK_JOINT_LOGS ?= 30000
SOAK_TORQUE_LOGS ?= 30000
SOAK_ADVICE_LOGS ?= 90
soak: SHELL := /bin/bash
soak: .SHELLFLAGS := -o pipefail -c
soak: $(STAMP)
	mkdir -p out
	MIRRORKIT_SOAK_UPSAMPLE_LOGS=$(SOAK_UPSAMPLE_LOGS) MIRRORKIT_SOAK_JOINT_LOGS=$(SOAK_JOINT_LOGS) \
	    MIRRORKIT_SOAK_TORQUE_LOGS=$(SOAK_TORQUE_LOGS) MIRRORKIT_SOAK_ADVICE_LOGS=$(SOAK_ADVICE_LOGS) \
	    $(BIN)/python -m pytest -q -s tests/bench/test_soak_upsample.py tests/bench/test_soak_joints.py \
	    tests/bench/test_soak_advice.py 2>&1 | tee out/soak.txt

# 10,000 mutated inputs through the command line (tests/test_fuzz.py); counts in out/fuzz.json,
# recorded in docs/reliability.md. `make test` runs 40 of them.
FUZZ_CASES ?= 10000
fuzz: $(STAMP)
	mkdir -p out
	MIRRORKIT_FUZZ_CASES=$(FUZZ_CASES) MIRRORKIT_FUZZ_REPORT=out/fuzz.json \
	    $(BIN)/python -m pytest -q -p no:cacheprovider tests/test_fuzz.py
	cat out/fuzz.json

fixtures: $(STAMP)
	$(BIN)/python fixtures/generate.py

# docs/figures/: the paper's comparison and the filter trade-off, and the demo's figure in the README.
figures: demo
	$(BIN)/python tools/plot_comparison.py
	cp out/demo/figures/$(README_FIGURE) docs/figures/demo_$(README_FIGURE)

golden: $(STAMP)
	$(BIN)/python -m pytest -q tests/test_golden.py --update-golden

# (mirrorkit/_aot: the builds of the removed numba.pycc step, issue 20, in older checkouts)
clean:
	rm -rf $(VENV) out build *.egg-info .pytest_cache .mypy_cache .ruff_cache mirrorkit/_aot
