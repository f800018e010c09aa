# `make lab` opens the course, `make lab-student` your own copy of it, `make test` passes every everyday test.
# Each creates .venv (Python 3.11, for pybullet's wheel) and installs the pinned stack if needed.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The course's JupyterLab defaults (no "official Jupyter news?" pop-up, no update check), installed
# into the environment's own settings, so the user's home is not touched.
LAB_SETTINGS := $(VENV)/share/jupyter/lab/settings/overrides.d/rcm_edu.json
# JupyterLab's first port; it moves up when the port is taken and prints the URL it serves.
PORT ?= 8888
AS_ROOT := $(if $(filter 0,$(shell id -u)),--allow-root)
LAB := $(BIN)/jupyter lab --ip=127.0.0.1 --port=$(PORT) --ServerApp.root_dir=. $(AS_ROOT)

.PHONY: install lab lab-student test test-core test-slow test-numerics bench bench-readme app demo generate student clean \
  grade-venv release autograde test-grading

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -c 'import sys; v = "%d.%d" % sys.version_info[:2]; sys.exit(v != "3.11" and \
	  f"rcm_edu needs Python 3.11 (pybullet 3.2.7 has wheels for 3.11 only), $(PYTHON) is {v}: make PYTHON=python3.11 ...")'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet pip==26.3
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[test]"
	touch $@

$(LAB_SETTINGS): jupyter/lab-overrides.json | $(STAMP)
	install -D -m 644 $< $@

install: $(STAMP) $(LAB_SETTINGS)

# The browser opens where there is one; elsewhere copy the printed http://127.0.0.1:... URL into a browser.
lab: $(STAMP) $(LAB_SETTINGS)
	$(LAB) --LabApp.default_url=/lab/tree/notebooks

# The student's own copy: student/ (answers removed) is written if missing, never overwritten.
lab-student: student $(LAB_SETTINGS)
	$(LAB) --LabApp.default_url=/lab/tree/student

# Everyday tests (under 5 minutes on 2 cores): lint, unit and property tests, doctests, nbval on every notebook.
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -m "not slow"

# The pure-maths floor on a bare install: a venv of its own with only `pip install -e . pytest` (numpy, sympy),
# running the floor's doctests and the tests that need nothing more. CORE_MODULES is tests/test_structure.py's FLOOR
# (a module NAME.py or a package NAME, below rcm_edu/).
CORE_VENV := .venv-core
# nbgrader's venv (see "Grading" below): made before the slow tests, which run the grading round trip.
GRADE_VENV := .venv-grade
CORE_MODULES := errors.py validation.py params.py _generated.py symbolic.py kinematics.py camera.py frame.py frustum.py \
  scene.py linkage.py robot.py control query.py imperfect.py
CORE_TESTS := tests/test_kinematics.py tests/test_symbolic.py tests/test_params.py tests/test_linkage.py \
  tests/test_structure.py

$(CORE_VENV)/.installed: pyproject.toml constraints.txt
	test -x $(CORE_VENV)/bin/python || $(PYTHON) -m venv $(CORE_VENV)
	$(CORE_VENV)/bin/python -m pip install --quiet -c constraints.txt -e . pytest
	touch $@

test-core: $(CORE_VENV)/.installed
	$(CORE_VENV)/bin/python -m pytest -o addopts="" -p no:cacheprovider --doctest-modules \
	  $(addprefix rcm_edu/,$(CORE_MODULES)) $(CORE_TESTS)

# What is slow: real browsers against JupyterLab and Voila, real servers probed over loopback.
test-slow: $(STAMP) $(LAB_SETTINGS) $(GRADE_VENV)/.installed
	$(BIN)/python -m pytest -m slow

# The notebooks again under nbval, on other numeric code paths (numpy without its AVX2/AVX-512 loops, a lower
# OpenBLAS kernel; see conftest.py): a stored output that holds only on this CPU fails here, not on a student's.
test-numerics: $(STAMP)
	$(BIN)/python -m pytest notebooks --other-code-paths

bench: $(STAMP)
	$(BIN)/python -m benchmarks

# The same, also writing the tracked benchmarks/results.md and the README's table.
bench-readme: $(STAMP)
	$(BIN)/python -m benchmarks --readme

# The click-to-target app alone in the browser: Voila in a Jupyter server on 127.0.0.1:$(APP_PORT) with a token
# (it prints the URL to open; add &resolution=640x360 for a lighter camera). At most 6 pages at once; a kernel no
# page uses is shut down after 10 min idle; a taken port is an error, never a move to another port.
APP_PORT ?= 8866
app: $(STAMP)
	$(BIN)/python -m rcm_edu app --port $(APP_PORT)

demo: $(STAMP)
	$(BIN)/python -m rcm_edu demo --out click_demo.png

student: $(STAMP)
	$(BIN)/python -m rcm_edu student student

generate: $(STAMP)
	$(BIN)/python -m rcm_edu.symbolic

clean:
	rm -rf $(VENV) $(CORE_VENV) $(GRADE_VENV) build *.egg-info

# --- Grading with nbgrader ------------------------------------------------------------------------------------------
# nbgrader lives in a venv of its own, never in .venv: installed, it turns on its instructor extensions in every
# Jupyter server of the environment. Its targets put that venv's bin first on PATH (`nbgrader db` and the kernels
# nbgrader starts are found by name there). COURSE is an nbgrader course directory (grading/ holds its config; a
# course keeps its own elsewhere, private); NOTEBOOKS the course notebooks whose `points-N` check cells are graded,
# one assignment per notebook (01_fk, 02_ik, ...); ASSIGNMENT, if given, the only one to release or grade.
COURSE ?= grading
NOTEBOOKS ?= notebooks
ASSIGNMENT ?=
NBGRADER := cd $(COURSE) && PATH="$(abspath $(GRADE_VENV))/bin:$$PATH" nbgrader
EACH_ASSIGNMENT := for a in $(or $(ASSIGNMENT),$$(ls $(COURSE)/source)); do

$(GRADE_VENV)/.installed: pyproject.toml constraints.txt
	test -x $(GRADE_VENV)/bin/python || $(PYTHON) -m venv $(GRADE_VENV)
	$(GRADE_VENV)/bin/python -m pip install --quiet pip==26.3
	$(GRADE_VENV)/bin/python -m pip install --quiet -c constraints.txt -e ".[grade]"
	touch $@

grade-venv: $(GRADE_VENV)/.installed

# The instructor's source written from $(NOTEBOOKS) into $(COURSE)/source/<notebook>/ (answers, autograder cells,
# hidden tests), then each assignment's student release in $(COURSE)/release/ (answers and hidden tests removed).
release: $(GRADE_VENV)/.installed
	$(GRADE_VENV)/bin/python -m rcm_edu nbgrader-source $(COURSE) --notebooks $(NOTEBOOKS)
	$(EACH_ASSIGNMENT) ($(NBGRADER) generate_assignment $$a --force) || exit 1; done

# Grade $(COURSE)/submitted/*/<assignment>/ into autograded/ and gradebook.db, then print each student's marks
# (an assignment nobody submitted is skipped).
autograde: $(GRADE_VENV)/.installed
	$(EACH_ASSIGNMENT) ls -d $(COURSE)/submitted/*/$$a >/dev/null 2>&1 || continue; \
	  ($(NBGRADER) autograde $$a --force) && $(GRADE_VENV)/bin/python grading/scores.py $(COURSE) $$a || exit 1; done

# The round trip on notebooks 01 and 02 from a fresh course directory: the source, the release, sample submissions
# (right, blank, the seed's formula, a borrowed answer, emptied test cells), autograde, the marks (about 3 min).
test-grading: $(STAMP) $(GRADE_VENV)/.installed
	RCM_EDU_GRADE_VENV=$(GRADE_VENV) $(BIN)/python -m pytest tests/test_grading.py -m slow
