# Two commands for a newcomer: `make run` (install + the paper's Sim 4) and
# `make test` (install + lint + tests). Everything lives in .venv.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PKGS := src/jem_msgs_py src/jem_description src/jem_dynamics_sim src/jem_controller src/jem_bringup
PKG_META := $(foreach p,$(PKGS),$(wildcard $(p)/setup.py $(p)/setup.cfg $(p)/package.xml))
# The compiled core: rebuilt (incrementally, in src/jem_core/build) when a source changes.
CORE := src/jem_core
CORE_SRC := $(CORE)/CMakeLists.txt $(CORE)/pyproject.toml $(wildcard $(CORE)/src/*.cpp $(CORE)/src/*.hpp)
PYTEST_ARGS ?=

.PHONY: install run test lint format bench results lock clean soak robustness robustness-estimate sweep-demo identify

install: $(STAMP)

# Rebuilt only when the requirements, pins, package metadata or the core's sources change.
# The core compiles against the venv's own pin (no build isolation): 2-4 minutes the first
# time, about 1.5 GB of RAM per translation unit.
$(STAMP): requirements.txt requirements-dev.txt requirements-build.txt constraints.txt $(PKG_META) $(CORE_SRC)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt pip setuptools wheel
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -r requirements.txt -r requirements-dev.txt -r requirements-build.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation $(foreach p,$(PKGS),-e $(p))
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e $(CORE)
	touch $(STAMP)

# The main job: the paper's Sim 4 (automatic switching on det A) through the ROS graph.
run: install
	$(BIN)/jem_sim run params/scenarios/sim4_auto.yaml --out bags/sim4_auto
	$(BIN)/jem_plot bags/sim4_auto -o bags/sim4_auto/sim4_auto.png --title "sim4_auto: vsc with mcc on det A, 3 m"

test: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest $(PYTEST_ARGS)

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: install
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: install
	$(BIN)/python bench/run_all.py

# All five scenarios (offline, bitwise equal to the ROS graph), the figures of
# docs/results.md and its tables: on the default model (the identified geometry, laws in
# restricted_printed), then on the public estimate with the printed laws
# (params/scenarios/estimate, fig*_estimate_*.png). A candidate model of the identification:
# docs/scripts/reproduce.py --params params/models/FILE.json (docs/identification.md).
results: install
	$(BIN)/python docs/scripts/reproduce.py
	$(BIN)/python docs/scripts/reproduce.py --scenarios params/scenarios/estimate --label estimate

# The robustness study of docs/robustness.md: vsc, mcc and sim4_auto, 200 runs of 40 s each
# under controller-model errors (params/sweeps/robust_*.yaml; about 15-30 min on 2 cores), on
# the default model; robustness-estimate: the same on the public estimate
# (params/sweeps/estimate/). Resumable: an interrupted run continues where it stopped. Then
# its figures and tables.
ROBUST := vsc mcc mcc_auto
robustness: install
	for s in $(ROBUST); do $(BIN)/jem_sweep run params/sweeps/robust_$$s.yaml --out bags/robustness/$$s || exit 1; done
	$(BIN)/jem_sweep report $(foreach s,$(ROBUST),bags/robustness/$(s)) --out docs/figures/robustness --title "Robustness to controller-model errors, default model"

robustness-estimate: install
	for s in $(ROBUST); do $(BIN)/jem_sweep run params/sweeps/estimate/robust_$$s.yaml --out bags/robustness_estimate/$$s || exit 1; done
	$(BIN)/jem_sweep report $(foreach s,$(ROBUST),bags/robustness_estimate/$(s)) --out docs/figures/robustness_estimate --title "Robustness to controller-model errors"

# The identification of docs/identification.md, its second search (section 6): CMA-ES over
# the model's free parameters from each committed start (params/models), 5 scenario runs per
# evaluation on the sweep engine, then the refinement from the best of the first start, the
# 40 s refinement and its three local searches, and the identified models' five runs to
# 40 s (several hours on 2 cores). Resumable: rerun to go on.
IDENTIFY_BUDGET ?= 480
IDENTIFY_WORKERS ?= 2
IDENTIFY_STARTS := identified_g038c11 start_g036c01
IDENTIFY := $(BIN)/jem_identify search --end-time 25 --workers $(IDENTIFY_WORKERS)
IDENTIFY_40 := $(BIN)/jem_identify search --end-time 40 --workers $(IDENTIFY_WORKERS)
identify: install
	for m in $(IDENTIFY_STARTS); do \
	  $(IDENTIFY) --out bags/identify_v2/from_$${m#*_} --x0 params/models/$$m.json \
	    --budget $(IDENTIFY_BUDGET) --sigma0 0.1 || exit 1; \
	done
	$(IDENTIFY) --out bags/identify_v2/from_g032c07 --x0 params/models/start_g032c07.json \
	  --budget 144 --sigma0 0.02
	$(BIN)/jem_identify evaluate --params params/models/identified_g003c06.json \
	  --out bags/identify_v2/g003c06 --workers $(IDENTIFY_WORKERS)
	$(IDENTIFY_40) --out bags/identify_v2/from_g003c06_40s \
	  --x0 params/models/identified_g003c06.json --budget 504 --sigma0 0.02
	$(IDENTIFY_40) --out bags/identify_v2/from_g020c09_40s \
	  --x0 params/models/start_g020c09.json --budget 192 --sigma0 0.005
	$(IDENTIFY_40) --out bags/identify_v2/from_g001c09_40s \
	  --x0 params/models/start_g001c09.json --budget 144 --sigma0 0.002
	$(BIN)/jem_identify evaluate --params params/models/identified_g007c10.json \
	  --out bags/identify_v2/g007c10 --workers $(IDENTIFY_WORKERS)
	$(IDENTIFY_40) --out bags/identify_v2/from_g007c10_40s \
	  --x0 params/models/identified_g007c10.json --budget 192 --sigma0 0.01 --seed 13
	$(BIN)/jem_identify evaluate --params params/models/identified_g006c10.json \
	  --out bags/identify_v2/g006c10 --workers $(IDENTIFY_WORKERS)

# A small real sweep (8 runs of 6 s): its table and figures in bags/sweep_demo.
sweep-demo: install
	$(BIN)/jem_sweep run params/sweeps/demo.yaml --out bags/sweep_demo
	$(BIN)/jem_sweep report bags/sweep_demo

# 10 minutes of the paper's Sim 2, plant in realtime with controller and recorder: memory
# growth per node, lost messages, counters, the run's outcome (bench/soak.py; not part of
# `make test`). SOAK_ARGS="--minutes 1", SOAK_ARGS="--gains soft".
soak: install
	$(BIN)/python bench/soak.py --minutes 10 $(SOAK_ARGS)

# Re-resolve the newest versions and rewrite the pins (a deliberate act).
lock:
	rm -rf .lockvenv && $(PYTHON) -m venv .lockvenv
	.lockvenv/bin/pip install --quiet -r requirements.txt -r requirements-dev.txt -r requirements-build.txt pytest-timeout
	{ echo "# Every distribution the venv holds, pinned: two installs a month apart get the same set."; \
	  echo "# Regenerate with: make lock"; \
	  .lockvenv/bin/pip freeze --all | sed 's/^scikit_build_core==/scikit-build-core==/' | grep -v '_' | grep -vE '^(rclpy|rcutils)=='; } > constraints.txt
	rm -rf .lockvenv

clean:
	rm -rf $(VENV) build *.egg-info src/*/*.egg-info src/*/build
