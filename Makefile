# Thin wrapper around the venv and the CLI. Every target sets itself up from environment.lock.
PYTHON_SYSTEM ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup test bench lock clean

setup: $(STAMP)

# The venv is rebuilt whenever the lock or the package metadata changes.
$(STAMP): environment.lock pyproject.toml
	$(PYTHON_SYSTEM) -m venv $(VENV)
	$(PY) -m pip install -qq --no-deps -r environment.lock
	$(PY) -m pip install -qq --no-deps --no-build-isolation -e .
	$(PY) -m pip check
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) -m curiosity_replay bench buffers
	$(PY) -m curiosity_replay bench learner

# Re-resolve the lock from the top-level requirements (needs the package registries).
lock:
	rm -rf /tmp/curiosity_replay_lock && $(PYTHON_SYSTEM) -m venv /tmp/curiosity_replay_lock
	/tmp/curiosity_replay_lock/bin/pip install --quiet torch==2.13.0 gymnasium mujoco==3.3.0 metaworld==3.1.1 \
	    packaging jupyter ipykernel papermill seaborn pandas numpy scipy tqdm pytest stable-baselines3 ray \
	    pyarrow matplotlib mypy ruff setuptools
	{ sed -n '1,3p' environment.lock; /tmp/curiosity_replay_lock/bin/pip freeze --all | grep -v '^pip==' \
	    | sed 's/^torch==2.13.0+cpu/torch==2.13.0/'; } > environment.lock.new && mv environment.lock.new environment.lock

clean:
	rm -rf $(VENV) .pytest_cache
