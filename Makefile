# Every target bootstraps .venv from the pinned requirements when it is missing.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.swimmer_sim-installed
ARGS   ?=
# pytest-xdist workers for `make test`: one per core of the 2-core reference machine.
TEST_WORKERS ?= 2
NPM    ?= npm
# The tests' MCAP checker (Node.js): its pinned npm packages, installed next to it.
MCAP_CHECK       := test/mcap_check
MCAP_CHECK_STAMP := $(MCAP_CHECK)/node_modules/.swimmer_sim-installed

.PHONY: run test bench lint figures venv mcap-check clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	# pip >= 21.3 installs the editable package the PEP 660 way: console scripts in .venv/bin
	# (an older pip falls back to `setup.py develop`, which follows setup.cfg's ament
	# script_dir and puts them in .venv/lib/swimmer_sim).
	$(PY) -m pip install --quiet --disable-pip-version-check pip==26.3
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	test -x $(VENV)/bin/sim_node
	touch $@

run: $(STAMP)
	$(PY) -m swimmer_sim.demo $(ARGS)

test: $(STAMP) mcap-check
	$(PY) -m ruff check swimmer_sim test bench setup.py
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile $(ARGS)

# Without node and npm there is nothing to install: the bag-validation tests then skip, or fail
# under CI=true, saying how to install them.
HAVE_NODE := $(shell command -v node >/dev/null 2>&1 && command -v $(NPM) >/dev/null 2>&1 \
	&& echo yes)
ifeq ($(HAVE_NODE),yes)
mcap-check: $(MCAP_CHECK_STAMP)
else
mcap-check:
	@echo "note: node/npm not found (apt-get install nodejs npm): bags will not be validated"
endif

$(MCAP_CHECK_STAMP): $(MCAP_CHECK)/package.json $(MCAP_CHECK)/package-lock.json
	cd $(MCAP_CHECK) && $(NPM) ci --no-audit --no-fund --loglevel=error
	touch $@

# One core: every ratio is per core, against a baseline measured in the same run.
bench: $(STAMP)
	NUMBA_NUM_THREADS=1 $(PY) bench/run_all.py $(ARGS)

lint: $(STAMP)
	$(PY) -m ruff check swimmer_sim test bench setup.py

figures: $(STAMP)
	$(PY) -m swimmer_sim.cli figures --out docs/figures --results docs/RESULTS.md

clean:
	rm -rf $(VENV) build install log *.egg-info $(MCAP_CHECK)/node_modules
	find swimmer_sim -name '*.nb[ic]' -delete
