# Two commands do everything on a fresh Debian 12 machine:
#   make run    -- the main job on the embedded default
#   make test   -- the fast test tier (what CI runs)
PY := .venv/bin/python
export NUMBA_CACHE_DIR ?= $(CURDIR)/.cache/numba
export XDG_CACHE_HOME ?= $(CURDIR)/.cache
export OMPI_MCA_rmaps_base_oversubscribe ?= 1

.PHONY: setup run test test-all bench clean-cache

setup:
	@bash tools/setup.sh

run: setup
	$(PY) -m hybrid.cli run

# The fast tier in two phases: most tests on two pytest-xdist workers (whole files per
# worker, one numba thread each, so the two cores are not oversubscribed), then the tests
# that start MPI ranks or run numba kernels on several threads, alone. A phase that selects
# nothing (exit 5) is not a failure; the first failing phase's code is returned.
WORKERS ?= 2
test: setup
	@rc=0; \
	if $(PY) -c "import xdist" 2>/dev/null && [ "$(WORKERS)" -gt 1 ]; then \
	  NUMBA_NUM_THREADS=1 $(PY) -m pytest -q -m "not slow and not mpi and not threads" \
	    -n $(WORKERS) --dist loadfile $(PYTEST_ARGS) || rc=$$?; \
	else \
	  $(PY) -m pytest -q -m "not slow and not mpi and not threads" $(PYTEST_ARGS) || rc=$$?; \
	fi; \
	[ $$rc -eq 5 ] && rc=0; \
	$(PY) -m pytest -q -m "not slow and (mpi or threads)" $(PYTEST_ARGS) || r2=$$?; \
	[ "$${r2:-0}" -eq 5 ] && r2=0; \
	[ $$rc -eq 0 ] && rc=$${r2:-0}; \
	exit $$rc

test-all: setup
	$(PY) -m pytest -q $(PYTEST_ARGS)

bench: setup
	$(PY) -m hybrid.cli bench mca --packing fcc --automata 20000 --steps 200 --json

clean-cache:
	rm -rf .cache
