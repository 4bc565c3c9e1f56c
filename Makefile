# wheelchair_ros: the two commands of the quick start are `make demo` and `make test`;
# each runs `make setup` first (idempotent: a few seconds when nothing changed).

PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python

.PHONY: setup test demo bench lock clean help

help:
	@echo "make demo   - run the main job (see README)"
	@echo "make test   - run the whole test suite"
	@echo "make bench  - run the benchmarks in bench/"
	@echo "make lock   - re-resolve requirements/requirements.in into requirements/constraints.txt"
	@echo "make clean  - remove .venv and build/"

setup:
	@$(PYTHON) tools/setup_env.py

test: setup
	$(VPY) -m pytest -q

demo: setup
	$(VENV)/bin/wheelchair-ros demo

bench: setup
	@for b in bench/bench_*.py; do echo "== $$b"; $(VPY) $$b || exit 1; done

lock:
	$(PYTHON) tools/lock.py

clean:
	rm -rf $(VENV) build
