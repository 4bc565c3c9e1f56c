# wheelchair_ros: the two commands of the quick start are `make demo` and `make test`;
# each runs `make setup` first (idempotent: a few seconds when nothing changed).

PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python

.PHONY: setup test test-under-load demo bench lock clean help

help:
	@echo "make demo   - run the main job (see README)"
	@echo "make test   - run the whole test suite"
	@echo "make test-under-load - the integration tests while CPU hogs occupy both cores"
	@echo "make bench  - run the benchmarks in bench/"
	@echo "make lock   - re-resolve requirements/requirements.in into requirements/constraints.txt"
	@echo "make clean  - remove .venv and build/"

setup:
	@$(PYTHON) tools/setup_env.py

test: setup
	$(VPY) -m pytest -q

# the integration tests (launch, flow, pipeline, record, demo) with a CPU hog per core at normal
# priority: replays must lose nothing on a busy machine. No reruns, no longer time caps.
UNDER_LOAD_TESTS := test/test_nodes_io_launch.py test/test_nodes_io_flow.py test/test_nodes_sci_pipeline.py \
	test/test_nodes_io_record.py test/test_nodes_sci_demo.py
test-under-load: setup
	$(VPY) tools/under_load.py --hogs 2 -- $(VPY) -m pytest -q $(UNDER_LOAD_TESTS)

demo: setup
	$(VENV)/bin/wheelchair-ros demo

bench: setup
	@for b in bench/bench_*.py; do echo "== $$b"; $(VPY) $$b || exit 1; done

lock:
	$(PYTHON) tools/lock.py

clean:
	rm -rf $(VENV) build
