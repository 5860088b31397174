# pivot-nav: every target creates .venv and installs what it needs on first use.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-dev

.PHONY: demo test test-fast lint bench bench-docs docs docs-serve install ouster lock clean

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev,ros]'
	@touch $(STAMP)

install: $(STAMP)

## Main job: one closed-loop trial of geometry-only and PIVOT over the paper's route.
demo: $(STAMP)
	$(BIN)/pivot demo --workers 2

## The whole test suite (sample-data tests skip when ../shared/data is absent), in two passes:
## everything but the ROS 2 tests on $(TEST_WORKERS) pytest workers, the longest first, handed
## out one by one (xdist's default first hands each worker a quarter of its share, so one worker
## got every long test); then the ROS 2 tests on their own, so that their nodes keep their
## real-time rates over DDS. The slowest 15 of pass 1 are listed (docs/development.md has the budget).
TEST_WORKERS ?= 2
XDIST := -n $(TEST_WORKERS) --maxschedchunk 1
test: $(STAMP) ouster
	$(BIN)/python -m pytest -q $(XDIST) -m "not ros" --durations=15
	$(BIN)/python -m pytest -q -m ros

## The unit tier only (no simulator drives, no DDS, no sample data): a minute or so.
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q $(XDIST) -m "not closed_loop and not ros and not real_data and not slow"

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/mypy

## All benchmarks (numbers printed, nothing asserted), into runs/bench-<timestamp>/.
bench: $(STAMP)
	$(BIN)/pip install --quiet -c constraints.txt -e '.[bench]'
	$(BIN)/python benchmarks/run_all.py

## docs/benchmarks.md from the newest runs/bench-*/ (RUN="runs/bench-A runs/bench-B" for others, in order).
bench-docs: $(STAMP)
	$(BIN)/python benchmarks/run_all.py --report docs/benchmarks.md $(foreach r,$(RUN),--run $(r))

## The user's guide as a site (site/); fails on a broken link or a bad docstring reference.
docs: $(STAMP)
	$(BIN)/pip install --quiet -c constraints.txt -e '.[docs]'
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

docs-serve: docs
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve

## Optional Ouster pcap/osf reader: ouster-sdk without its stale rosbags/psutil pins.
ouster: $(VENV)/.installed-ouster
$(VENV)/.installed-ouster: $(STAMP)
	$(BIN)/python -m pip install --quiet --no-deps -c constraints-ouster.txt ouster-sdk
	$(BIN)/python -m pip install --quiet -c constraints.txt -c constraints-ouster.txt -r requirements-ouster.txt
	@echo "ouster-sdk installed without its rosbags==0.9.23/psutil<6 pins (see docs/formats.md);"
	@echo "pip's resolver complaints about those pins above are expected."
	@touch $@

lock:
	$(BIN)/python -m pip freeze --exclude-editable | grep -v -i '^ouster-sdk' > constraints.txt

clean:
	rm -rf $(VENV) site .pytest_cache .mypy_cache .ruff_cache
