# The README's two commands. Each creates .venv and installs the project on a fresh machine.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# CPU build on this machine's disk; installed only when torch is not importable yet.
TORCH_SPEC ?= torch==2.13.0

.PHONY: setup setup-run test test-fast run bench lint fuzz soak results clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

# make run needs the train extra only; make test installs the rest
setup-run: $(PY)
	$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install -q "$(TORCH_SPEC)"
	$(PY) -m pip install -q -e ".[train]"

setup: setup-run
	$(PY) -m pip install -q -e ".[train,dev,rl,tune]"

lint: setup
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m mypy

test: lint
	$(PY) -m pytest -q -n 2

# For development: the suite without the slow tests (wheel installs, throwaway venvs).
test-fast: setup
	$(PY) -m pytest -q -n 2 -m "not slow"

# The main job: a short default training on office, then the evaluation table with PPO
# beside the heuristics.
RUN_STEPS ?= 40000
run: setup-run
	$(PY) train.py --config office_ppo --total_timesteps $(RUN_STEPS) \
		--run_name make_run
	$(PY) evaluate.py --scenario office --episodes 20 --seed 0 --out results/office \
		--policies random,sweep,greedy,independent,paper,central,ppo:runs/make_run/model.zip \
		--baseline random,paper

# Each script's output is also kept in docs/bench/<script>.txt (docs/performance.md).
bench: setup
	$(PY) -m pip install -q mpe2 "pettingzoo[sisl]"
	$(PY) benchmarks/record.py benchmarks/bench_core.py
	$(PY) benchmarks/record.py benchmarks/bench_env.py
	$(PY) benchmarks/record.py benchmarks/instructions.py
	$(PY) benchmarks/record.py benchmarks/bench_vector.py
	$(PY) benchmarks/record.py benchmarks/compiled_floor.py
	$(PY) benchmarks/record.py benchmarks/cold_start.py
	$(PY) benchmarks/record.py benchmarks/v1_invariants.py
	$(PY) benchmarks/record.py benchmarks/workers.py
	$(PY) benchmarks/record.py benchmarks/bench_train.py

# The scenario mutation fuzz and the entry-point fuzz with more cases (the suite runs 300
# and 200).
FUZZ_EXAMPLES ?= 20000
fuzz: setup
	COSEARCH_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) $(PY) -m pytest -q tests/test_hostile_input.py \
		-k "fuzz" --hypothesis-show-statistics

# The random-action soak with the invariant checks (not part of make test).
SOAK_STEPS ?= 1000000
soak: setup
	$(PY) benchmarks/soak.py --steps $(SOAK_STEPS) --env both

# docs/results.md's tables: every command rerun into docs/results/, then rendered.
results: setup
	$(PY) benchmarks/results.py run

clean:
	rm -rf $(VENV) build dist *.egg-info
