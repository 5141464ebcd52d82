# egospeedup: `make demo` runs the pipeline on the bundled data, `make test` the tests.
# Both set up .venv themselves on a fresh clone.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out/demo

.PHONY: install test test-slow lint format demo experiment paper example lerobot-example bench sweep data example-data clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[dev]'
	touch $(STAMP)

test: install
	$(PY) -m pytest -q -m "not slow"

test-slow: install
	$(PY) -m pytest -q -m slow

lint: install
	$(BIN)/ruff check egospeedup tests bench
	$(BIN)/ruff format --check egospeedup tests bench

format: install
	$(BIN)/ruff format egospeedup tests bench
	$(BIN)/ruff check --fix egospeedup tests bench

DEMO_STEPS ?= 3000
DEMO_TRIALS ?= 20
VIDEO ?= 0

# The whole pipeline on the bundled Block data, with a small training budget: Nominal and
# EgoSpeedUp trained side by side (one core each), then evaluated on the same paired trials.
demo: install
	@mkdir -p $(OUT)
	@date +%s > $(OUT)/.t0
	$(BIN)/egospeedup tempo data/block/robot.h5 data/block/human.csv -o $(OUT)/tempo.csv --plot $(OUT)/tempo.png
	$(BIN)/egospeedup retime data/block/robot.h5 --tempo $(OUT)/tempo.csv -o $(OUT)/egospeedup.h5
	$(BIN)/egospeedup retime data/block/robot.h5 --factor 1 -o $(OUT)/nominal.h5
	$(BIN)/egospeedup eval --task block --replay $(OUT)/nominal.h5 --episodes 10 -o $(OUT)/replay_nominal
	$(BIN)/egospeedup eval --task block --replay $(OUT)/egospeedup.h5 --episodes 10 -o $(OUT)/replay_egospeedup
	rm -rf $(OUT)/runs
	$(BIN)/egospeedup train $(OUT)/nominal.h5 -o $(OUT)/runs/nominal --steps $(DEMO_STEPS) --threads 1 & p1=$$!; \
	$(BIN)/egospeedup train $(OUT)/egospeedup.h5 -o $(OUT)/runs/egospeedup --steps $(DEMO_STEPS) --threads 1 & p2=$$!; \
	wait $$p1 && wait $$p2
	$(BIN)/egospeedup eval $(OUT)/runs/nominal $(OUT)/runs/egospeedup --task block --trials $(DEMO_TRIALS) --workers 2 -o $(OUT)/eval --video $(VIDEO)
	@echo "demo outputs in $(OUT)/ (table: $(OUT)/eval/table.md); $$(( $$(date +%s) - $$(cat $(OUT)/.t0) )) s"

TASK ?= block
# Training steps (batch 256): the task's budget, defined once in
# egospeedup.policy.config.TASK_STEPS (Block 6 000, Rope 12 000), read once when the
# recipe runs (after install); STEPS=N overrides it.
STEPS ?= $(eval STEPS := $(shell $(PY) -c "import sys; from egospeedup.policy.config import TASK_STEPS as s; \
	t = '$(TASK)'; print(s[t]) if t in s else sys.exit(f'make: unknown TASK={t}; expected one of: {\", \".join(s)}')"))$(STEPS)
TRIALS ?= 50
SEEDS ?= --seed 0 --seed 1
JOBS ?= 2
RUNS ?= runs/$(TASK)

# Nominal, Global 2x and EgoSpeedUp for one task: every method with 2 training seeds and
# the task's STEPS, the six policies in JOBS training processes side by side (one thread
# each), then 50 held-out configurations x 2 training seeds = 100 paired trials per method.
experiment: install
	@test -n "$(STEPS)" || exit 2
	@mkdir -p $(RUNS)
	@date +%s > $(RUNS)/.t0
	$(BIN)/egospeedup tempo data/$(TASK)/robot.h5 data/$(TASK)/human.csv -o $(RUNS)/tempo.csv --plot $(RUNS)/tempo.png
	$(BIN)/egospeedup retime data/$(TASK)/robot.h5 --factor 1 -o $(RUNS)/nominal.h5
	$(BIN)/egospeedup retime data/$(TASK)/robot.h5 --factor 2 -o $(RUNS)/global2x.h5
	$(BIN)/egospeedup retime data/$(TASK)/robot.h5 --tempo $(RUNS)/tempo.csv -o $(RUNS)/egospeedup.h5
	rm -rf $(RUNS)/policies
	$(BIN)/egospeedup train $(RUNS)/nominal.h5 $(RUNS)/global2x.h5 $(RUNS)/egospeedup.h5 -o $(RUNS)/policies --steps $(STEPS) $(SEEDS) --jobs $(JOBS) --threads $(JOBS)
	$(BIN)/egospeedup eval $(RUNS)/policies/nominal $(RUNS)/policies/global2x $(RUNS)/policies/egospeedup --task $(TASK) --trials $(TRIALS) --workers 2 -o $(RUNS)/eval --video $(VIDEO)
	@echo "make experiment TASK=$(TASK): $$(( $$(date +%s) - $$(cat $(RUNS)/.t0) )) s"

example: install
	@mkdir -p $(OUT)/example
	$(BIN)/egospeedup tempo data/example/robot.h5 data/example/human.csv -o $(OUT)/example/tempo.csv --plot $(OUT)/example/tempo.png
	$(BIN)/egospeedup retime data/example/robot.h5 --tempo $(OUT)/example/tempo.csv -o $(OUT)/example/retimed.h5

bench: install
	$(PY) bench/bench_retime.py
	$(PY) bench/bench_sim.py
	$(PY) bench/bench_policy.py
	$(PY) bench/bench_train.py

sweep: install
	$(PY) bench/tempo_sweep.py

data: install
	$(BIN)/egospeedup collect --task block --robot-demos 80 --human-demos 40 --seed 0 --workers 2 -o data/block --overwrite
	$(BIN)/egospeedup collect --task rope --robot-demos 240 --human-demos 40 --seed 0 --workers 2 -o data/rope --overwrite

# LeRobot in and out on the bundled example: the retimed example becomes a LeRobot v3.0
# dataset (resampled by its tempo), which is imported back and segmented.
lerobot-example: example
	rm -rf $(OUT)/lerobot && mkdir -p $(OUT)/lerobot
	$(BIN)/egospeedup export-lerobot $(OUT)/example/retimed.h5 -o $(OUT)/lerobot/example_fast
	$(BIN)/egospeedup import-lerobot $(OUT)/lerobot/example_fast -o $(OUT)/lerobot/imported.h5
	$(BIN)/egospeedup segment $(OUT)/lerobot/imported.h5 --onset motion -o $(OUT)/lerobot/phases.csv

example-data: install
	$(PY) -m egospeedup.synthetic data/example

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache *.egg-info

PAPER ?= runs/paper
PAPER_STEPS ?=
PAPER_ARGS ?=

# The paper's Table I and II on both tasks: every method x 2 training seeds, 50 held-out
# configurations each, at each task's budget (TASK_STEPS; PAPER_STEPS=N for one budget).
# Resumable: run it again and it skips every finished step. JOBS steps (one core each;
# an evaluation takes its workers) run side by side, each logging to $(PAPER)/logs/.
# PAPER_ARGS passes more options, e.g. PAPER_ARGS="--task rope --methods nominal egospeedup".
paper: install
	$(PY) -m egospeedup.paper --out $(PAPER) $(if $(PAPER_STEPS),--steps $(PAPER_STEPS)) --trials $(TRIALS) --jobs $(JOBS) $(PAPER_ARGS)
