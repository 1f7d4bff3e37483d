# Thin wrapper around the venv and the CLI. Every target sets itself up from environment.lock.
PYTHON_SYSTEM ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup check test bench reproduce figure report campaign lock clean

# make reproduce [PROFILE=quick|paper|smoke] [SEEDS=0-2] [WORKERS=2] [MISSING=skip|train]; make figure ID=fig10 [PROFILE=...]
PROFILE ?= quick
SEEDS ?=
WORKERS ?= 2
SEED_ARG = $(if $(SEEDS),--seeds $(SEEDS))
MISSING ?= skip

# setup also says whether MuJoCo can render headless (Fig. 9), and how to install OSMesa when it cannot.
setup: $(STAMP)
	@$(PY) -m curiosity_paper.render --check

# The venv is rebuilt whenever the lock or the package metadata changes.
$(STAMP): environment.lock pyproject.toml
	$(PYTHON_SYSTEM) -m venv $(VENV)
	$(PY) -m pip install -qq --no-deps -r environment.lock
	$(PY) -m pip install -qq --no-deps --no-build-isolation -e .
	$(PY) -m pip check
	touch $(STAMP)

# Tests run in TEST_WORKERS pytest-xdist processes (one per core here), a test module in one of them (its
# module fixtures build once); TEST_WORKERS=0 runs them all in this one.
TEST_WORKERS ?= 2
XDIST = -n $(TEST_WORKERS) --dist loadfile

# The fast loop: lint, types and the unit tests (no learning runs, papermill kernels or wheel builds).
check: $(STAMP)
	$(VENV)/bin/ruff check lib tests benchmarks paper/checks
	$(VENV)/bin/mypy
	$(PY) -m pytest -q $(XDIST) -m "not slow and not integration and not notebook"

# Everything, the fast tier included: what CI runs (.ci/run). --durations lists the slowest tests.
test: setup
	$(PY) -m pytest -q $(XDIST) --durations=15

bench: $(STAMP)
	$(PY) -m benchmarks buffers
	$(PY) -m benchmarks learner

# Every manifest entry (paper/artifacts.toml), in order, then paper/REPRODUCTION.md. With the default
# quick profile the shipped Pendulum results render at once. It never trains by default (MISSING=skip):
# missing runs are listed with the exact command and the estimated cost; MISSING=train trains them.
reproduce: setup
	$(PY) -m curiosity_paper reproduce --profile $(PROFILE) $(SEED_ARG) --workers $(WORKERS) --missing $(MISSING)
	$(PY) -m curiosity_paper report --profile $(PROFILE) $(SEED_ARG)

figure: $(STAMP)
	@test -n "$(ID)" || { echo "usage: make figure ID=fig10 [PROFILE=quick] (ids: make figure ID=list)"; exit 2; }
	@if [ "$(ID)" = list ]; then $(PY) -m curiosity_paper reproduce --list; \
	else $(PY) -m curiosity_paper reproduce --only $(ID) --profile $(PROFILE) $(SEED_ARG) --workers $(WORKERS); fi

# make campaign [WORKERS=2] [RESULTS=results] [DRY_RUN=1] [HOURS=2.5 | STOP_AFTER=2.5] [PARKED=dir]
#     [CURIOSITY_THREAD=1]: train the first missing runs of paper/campaign.toml (DRY_RUN=1 lists every run with
# its state and the CPU hours left; HOURS starts only the runs whose estimated time left fits in that budget;
# STOP_AFTER stops every run at that limit with a checkpoint and parks it into PARKED, where the next campaign
# resumes it; CURIOSITY_THREAD=1 gives each curiosity run's ensemble a second thread, for WORKERS=1 on two
# cores); then `campaign --ship` moves them into paper/results/.
RESULTS ?= results
DRY_RUN ?=
HOURS ?=
STOP_AFTER ?=
PARKED ?=
CURIOSITY_THREAD ?=
campaign: $(STAMP)
	$(PY) -m curiosity_paper campaign --workers $(WORKERS) --results $(RESULTS) $(if $(DRY_RUN),--dry-run) \
		$(if $(HOURS),--hours $(HOURS)) $(if $(STOP_AFTER),--stop-after $(STOP_AFTER)) \
		$(if $(PARKED),--parked $(PARKED)) $(if $(CURIOSITY_THREAD),--curiosity-thread)

report: $(STAMP)
	$(PY) -m curiosity_paper report --profile $(PROFILE) $(SEED_ARG)

# Re-resolve the lock from the top-level requirements (needs the package registries).
lock:
	rm -rf /tmp/curiosity_replay_lock && $(PYTHON_SYSTEM) -m venv /tmp/curiosity_replay_lock
	/tmp/curiosity_replay_lock/bin/pip install --quiet torch==2.13.0 gymnasium mujoco==3.3.0 metaworld==3.1.1 \
	    packaging jupyter ipykernel papermill seaborn pandas numpy scipy tqdm pytest pytest-xdist hypothesis stable-baselines3 ray \
	    pyarrow matplotlib mypy ruff setuptools tensorboard
	{ sed -n '1,3p' environment.lock; /tmp/curiosity_replay_lock/bin/pip freeze --all | grep -v '^pip==' \
	    | sed 's/^torch==2.13.0+cpu/torch==2.13.0/'; } > environment.lock.new && mv environment.lock.new environment.lock

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
