# The two commands a newcomer needs (see README.md):
#   make course   set everything up and open the course in JupyterLab
#   make test     set everything up if needed and run every test
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: course test setup browser lint exercises notebooks portability gallery stress clean

$(STAMP): environment.lock pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info[:2] == (3, 11), "minisac needs Python 3.11, found " + sys.version' \
	  || { echo "Python 3.11 is required: set PYTHON=/path/to/python3.11"; exit 1; }
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade "pip>=23.2"
	$(BIN)/python -m pip install --quiet -r environment.lock
	$(BIN)/python -m pip install --quiet --no-deps -e .
	$(BIN)/python -m ipykernel install --user --name minisac --display-name "Python (minisac)"
	touch $(STAMP)

# The browser tests (tests/e2e) drive Debian's Chromium; without it they are skipped with a
# one-line reason. Neither `make test` nor `make course` installs it: this target does, as root
# (`sudo make browser`); .ci/run calls it.
browser:
	@command -v chromium >/dev/null 2>&1 || (apt-get update && apt-get install -y chromium fonts-noto-color-emoji)

setup: $(STAMP)

course: setup
	MUJOCO_GL=egl $(BIN)/jupyter lab notebooks/00_setup_check.ipynb

test: setup
	MUJOCO_GL=egl OMP_NUM_THREADS=1 $(BIN)/python -m pytest tests/
	MUJOCO_GL=egl OMP_NUM_THREADS=1 $(BIN)/python -m pytest --nbval notebooks/ --nbval-current-env --nbval-sanitize-with notebooks/nbval_sanitize.cfg -p no:cacheprovider

lint: setup
	$(BIN)/ruff check minisac tests bench tools notebooks solutions
	$(BIN)/ruff format --check minisac tests bench tools notebooks solutions

# Retake the README gallery (docs/gallery/*.png) with the browser tests.
gallery: setup
	MINISAC_GALLERY=1 MUJOCO_GL=egl OMP_NUM_THREADS=1 $(BIN)/python -m pytest tests/e2e -p no:cacheprovider

exercises: setup
	$(BIN)/python -m minisac.exercises build

# Update each .ipynb from its jupytext source and execute it (NB=notebooks/NN_name.py for one).
notebooks: setup
	$(BIN)/python tools/make_notebooks.py $(NB)

# Strict nbval and the reproducibility tests under numeric profiles that emulate other CPUs
# (PROFILES="no-avx threads2" for some; see tools/portability.py).
portability: setup
	$(BIN)/python tools/portability.py $(foreach p,$(PROFILES),--profile $(p))

# The tests that interrupt, kill or time out a process (marker `interrupts`), REPEATS times as the
# machine is and REPEATS times beside two CPU-burning processes, interleaved: pass counts and
# times per test (docs/test-timing.md). Needs the Ray extra for the two-node Ray test.
REPEATS ?= 10
stress: setup
	$(BIN)/python tools/stress.py --repeats $(REPEATS) --burners 2 --out stress.json

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
