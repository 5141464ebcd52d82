# egospeedup: `make demo` runs the pipeline on the bundled data, `make test` the tests.
# Both set up .venv themselves on a fresh clone.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out/demo

.PHONY: install test test-slow lint format demo bench sweep data example-data clean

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

demo: install
	@mkdir -p $(OUT)
	$(BIN)/egospeedup tempo data/example/robot.h5 data/example/human.csv -o $(OUT)/tempo.csv --plot $(OUT)/tempo.png
	$(BIN)/egospeedup retime data/example/robot.h5 --tempo $(OUT)/tempo.csv -o $(OUT)/retimed.h5
	$(BIN)/egospeedup retime data/example/robot.h5 --factor 2 -o $(OUT)/global2x.h5
	@echo "--- the simulated Block task: human tempo vs nominal, replayed open-loop on the UR5e"
	$(BIN)/egospeedup tempo data/block/robot.h5 data/block/human.csv -o $(OUT)/block_tempo.csv --plot $(OUT)/block_tempo.png
	$(BIN)/egospeedup retime data/block/robot.h5 --tempo $(OUT)/block_tempo.csv -o $(OUT)/block_egospeedup.h5
	$(BIN)/egospeedup retime data/block/robot.h5 --factor 1 -o $(OUT)/block_nominal.h5
	$(BIN)/egospeedup eval --task block --replay $(OUT)/block_nominal.h5 --episodes 10 -o $(OUT)/replay_nominal
	$(BIN)/egospeedup eval --task block --replay $(OUT)/block_egospeedup.h5 --episodes 10 -o $(OUT)/replay_egospeedup
	@echo "demo outputs in $(OUT)/"

bench: install
	$(PY) bench/bench_retime.py
	$(PY) bench/bench_sim.py

sweep: install
	$(PY) bench/tempo_sweep.py

data: install
	$(BIN)/egospeedup collect --task block --robot-demos 80 --human-demos 40 --seed 0 -o data/block
	$(BIN)/egospeedup collect --task rope --robot-demos 80 --human-demos 40 --seed 0 -o data/rope

example-data: install
	$(PY) -m egospeedup.synthetic data/example

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache *.egg-info
