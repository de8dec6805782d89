# homolift: two commands for a fresh machine (see README, Quick start).
#   make demo   create the environment, install everything, run the main job on the mock vehicle
#   make test   create the environment if needed, run the whole test suite
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test ci-flight homogeneity venv native lint bench clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# exactly this torch first: a CPU wheel on these machines' disk (a newer one pulls CUDA)
	$(BIN)/python -m pip install --quiet torch==2.13.0
	# compiled by the native rule below (one build, not two, on a fresh machine)
	HOMOLIFT_PURE_PYTHON=1 $(BIN)/python -m pip install --quiet -e '.[train,dev]'
	touch $(STAMP)

# the mock's per-frame modules compiled by mypyc (setup.py; `pip install .` compiles them too):
# rebuilt when one of them changed since, which sitl_mock would otherwise run from source
NATIVE := sitl_mock/_native.json
NATIVE_SRC := $(sort $(shell grep -o 'sitl_mock/[a-z_]*\.py' setup.py))
native: $(NATIVE)

$(NATIVE): setup.py $(NATIVE_SRC) | $(STAMP)
	$(BIN)/python setup.py --quiet build_ext --inplace

# the main job: the paper's 25-trial first-swing campaign against lockstep mock vehicles
demo: $(STAMP) $(NATIVE)
	$(BIN)/companion fly flights/paper_first_swing.yaml --sim --dashboard --jobs 2 \
		--json out/paper_first_swing.json --report out/report

# three trials, one per paper cable length; fails when a trial fails (.ci/run)
ci-flight: $(STAMP) $(NATIVE)
	$(BIN)/companion fly flights/ci_smoke.yaml --sim --jobs 2 --min-success 1.0 --json out/ci_smoke.json

# the homogeneity demonstration (residuals of Theorems 1 and 2 by simulation, and a figure)
homogeneity: $(STAMP)
	$(BIN)/policies demo --plot out/homogeneity.png --json out/homogeneity.json

test: $(STAMP) $(NATIVE)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy

clean:
	rm -rf $(VENV) out build .pytest_cache .mypy_cache .ruff_cache $(NATIVE) sitl_mock/*.so
