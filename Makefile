# wheelchair_ros: the two commands of the quick start are `make demo` and `make test`;
# each runs `make setup` first (idempotent: a few seconds when nothing changed).
#
# PYTHON is the interpreter of the venv VENV. One venv per Python can coexist, e.g.
#   make test                                    # Python 3 (here 3.11) in .venv
#   make test PYTHON=python3.12 VENV=.venv-3.12  # the same as `make test-py312`
# tools/find_python turns PYTHON into the interpreter's path (a pyenv version that is installed
# but not selected included).

PYTHON ?= python3
VENV ?= .venv
VPY := $(VENV)/bin/python
PY = $(or $(shell tools/find_python $(PYTHON)),$(PYTHON))
PYTHON312 ?= python3.12
VENV312 ?= .venv-3.12

.PHONY: setup test test-under-load test-py312 demo bench lock reliability clean help

help:
	@echo "make demo   - run the main job (see README)"
	@echo "make test   - run the whole test suite"
	@echo "make test-under-load - the integration tests while CPU hogs occupy both cores"
	@echo "make test-py312 - the same with Python 3.12 in $(VENV312)"
	@echo "make bench  - run the benchmarks in bench/"
	@echo "make reliability - run the hostile-input tests and regenerate docs/reliability.md"
	@echo "make lock   - re-resolve requirements/requirements.in into requirements/constraints.txt"
	@echo "make clean  - remove $(VENV), $(VENV312) and build/"

setup:
	@$(PY) tools/setup_env.py --venv $(VENV)

test: setup
	$(VPY) -m pytest -q

# the integration tests (launch, flow, pipeline, record, demo) with a CPU hog per core at normal
# priority: replays must lose nothing on a busy machine. No reruns, no longer time caps.
# Every lab-quirk replay (test_nodes_sci_quirk_replays.py) and the calibrated replay run here
# (WHEELCHAIR_LONG_REPLAYS=1); make test runs one quirk replay.
UNDER_LOAD_TESTS := test/test_nodes_io_launch.py test/test_nodes_io_flow.py test/test_nodes_sci_pipeline.py \
	test/test_nodes_io_record.py test/test_nodes_sci_demo.py test/test_nodes_sci_quirk_replays.py \
	test/test_nodes_sci_calibration_replay.py
test-under-load: setup
	WHEELCHAIR_LONG_REPLAYS=1 $(VPY) tools/under_load.py --hogs 2 -- $(VPY) -m pytest -q $(UNDER_LOAD_TESTS)
test-py312:
	@tools/find_python $(PYTHON312) >/dev/null || { echo "no CPython 3.12 runs here ($(PYTHON312)); install it or name it: make test-py312 PYTHON312=/path/to/python3.12"; exit 1; }
	@$(MAKE) --no-print-directory test PYTHON=$(PYTHON312) VENV=$(VENV312)

demo: setup
	$(VENV)/bin/wheelchair-ros demo --solve-each-cycle

bench: setup
	@for b in bench/bench_*.py; do echo "== $$b"; $(VPY) $$b || exit 1; done

lock:
	$(PY) tools/lock.py

# the table of bad input the tests try (every test/*.py with a HOSTILE_CASES list), with each case's outcome
reliability: setup
	$(VPY) tools/reliability_table.py --run > docs/reliability.md

clean:
	rm -rf $(VENV) $(VENV312) build
