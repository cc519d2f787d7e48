# One command each:  `make run` (set up + the default job)  and  `make test` (set up + the tests).
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: setup run test test-slow test-all lint bench clean experiment ui-deps screenshots

$(STAMP): pyproject.toml constraints.txt
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) (Python 3.11) on PATH, or run make PYTHON=/path/to/python3.11"; exit 1; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[service,plots,test,lint]'
	touch $(STAMP)

setup: $(STAMP)

run: $(STAMP)
	$(VENV)/bin/graspgrid run

# pytest exits 5 when it collected no tests: that is a failure here, not a pass.
# `make test` runs the default selection (not slow, not chaos) on TEST_WORKERS pytest-xdist workers, test by test
# (`--dist loadgroup`): the tests of a module with a module-scoped fixture (a controller, a finished job) form one
# xdist_group and run on one worker, so the fixture is built once (tests/conftest.py groups them; the modules on the
# Ray cluster go first). `make test-slow` runs the slow tests the same way, then the chaos tests in one process
# (they count retries and kill workers: no neighbours). `make test-all` runs both targets.
TEST_WORKERS ?= 2
PYTEST_RC = rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest collected no tests" >&2; exit 1; fi; exit $$rc

test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup; $(PYTEST_RC)

test-slow: $(STAMP)
	$(PY) -m pytest -q -m "slow and not chaos" -n $(TEST_WORKERS) --dist loadgroup; $(PYTEST_RC)
	$(PY) -m pytest -q -m chaos; $(PYTEST_RC)

test-all: test test-slow

# Settings in pyproject.toml ([tool.ruff], [tool.mypy]). All three run; any failure fails the target.
lint: $(STAMP)
	@rc=0; \
	$(VENV)/bin/ruff check . || rc=1; \
	$(VENV)/bin/ruff format --check . || rc=1; \
	$(VENV)/bin/mypy || rc=1; \
	exit $$rc

# Every benchmark in bench/ with quick settings (the scripts' defaults are the full measurements that
# README.md quotes). Each script prints one JSON object as its last line; `make bench` keeps each script's
# output in $(BENCH_DIR)/<name>.log and one line per script, {"script", "args", "result"}, in $(BENCH_OUT),
# and prints those lines at the end. bench/compare_samplers.py is the experiment (`make experiment`).
BENCH_DIR ?= results/bench
BENCH_OUT := $(BENCH_DIR)/bench.jsonl
# every bench/*.py but the experiment; a script without BENCH_ARGS_<name> runs with its own defaults
BENCHES   := $(filter-out compare_samplers,$(basename $(notdir $(sort $(wildcard bench/*.py)))))
BENCH_ARGS_grid_sizes    := --objects 025_mug 037_scissors
BENCH_ARGS_outcome_rates := --step 0.02 --level 1 025_mug
BENCH_ARGS_filter        := --objects 025_mug --orientations 3 --pure-every 0 --no-projection
BENCH_ARGS_metrics       := --refs 20000 --samples 60000 --brute 50 --workers 1
BENCH_ARGS_samplers      := --objects 025_mug --n 50 --qmc none
BENCH_ARGS_sim           := --objects 004_sugar_box --n 30 --threads 1
BENCH_ARGS_fidelity      := --n 40
BENCH_ARGS_pipeline      := --step 0.02 --level 0 --no-sim
BENCH_ARGS_api_load      := --jobs 200 --pollers 10 --seconds 5
BENCH_ARGS_grippers      := --objects 025_mug --step 0.04 --level 1 --grippers franka_panda,robotiq_2f85
BENCH_RECORD = $(PY) -c 'import json, sys; n, a, p = sys.argv[1:]; last = open(p).read().splitlines()[-1]; \
	print(json.dumps({"script": n, "args": a, "result": json.loads(last)}))'

define bench_one
echo "== bench/$(1).py $(BENCH_ARGS_$(1))"; \
{ $(PY) bench/$(1).py $(BENCH_ARGS_$(1)); echo $$? > $(BENCH_DIR)/$(1).rc; } | tee $(BENCH_DIR)/$(1).log; \
if [ "$$(cat $(BENCH_DIR)/$(1).rc)" = 0 ] && $(BENCH_RECORD) bench/$(1).py "$(BENCH_ARGS_$(1))" $(BENCH_DIR)/$(1).log >> $(BENCH_OUT); \
then :; else echo "bench/$(1).py failed (or its last line is not JSON)" >&2; failed="$$failed $(1)"; fi;
endef

bench: $(STAMP)
	@mkdir -p $(BENCH_DIR); : > $(BENCH_OUT); failed=""; \
	$(foreach b,$(BENCHES),$(call bench_one,$(b))) \
	echo "== $(BENCH_OUT)"; cat $(BENCH_OUT); \
	if [ -n "$$failed" ]; then echo "failed:$$failed" >&2; exit 1; fi

# The browser the dashboard / `graspgrid view` tests drive (system Chromium; they skip without one). Debian, as root.
ui-deps:
	@command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || \
	  { apt-get update && apt-get install -y chromium; }

# Refresh docs/screenshots/ (login, jobs list, job 3D view, evaluation page) from the dashboard's browser test.
screenshots: $(STAMP) ui-deps
	GRASPGRID_SCREENSHOTS=docs/screenshots $(PY) -m pytest -q tests/service/test_ui_browser.py

# The paper's sampler comparison at its budget on the YCB mug, sugar box (1 cm reference) and banana (2 cm); resumable,
# hours on 2 cores (docs/sampler_comparison.md; `.venv/bin/python bench/compare_samplers.py --plan` predicts the time).
experiment: $(STAMP)
	$(PY) bench/compare_samplers.py

clean:
	rm -rf $(VENV) results .pytest_cache
