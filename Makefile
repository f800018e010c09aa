# Two commands do all the set-up: `make lab` opens the course, `make test` passes every test.
# Both create .venv (Python 3.11, for pybullet's wheel) and install the pinned stack if needed.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The course's JupyterLab defaults (no "official Jupyter news?" pop-up, no update check), installed
# into the environment's own settings, so the user's home is not touched.
LAB_SETTINGS := $(VENV)/share/jupyter/lab/settings/overrides.d/rcm_edu.json

.PHONY: install lab test bench app demo generate student clean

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

lab: $(STAMP) $(LAB_SETTINGS)
	$(BIN)/jupyter lab --no-browser --ip=127.0.0.1 --ServerApp.root_dir=notebooks $(if $(filter 0,$(shell id -u)),--allow-root)

test: $(STAMP) $(LAB_SETTINGS)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python -m benchmarks

# The click-to-target app alone in the browser (Voila, 127.0.0.1:8866; ?resolution=640x360 for a lighter camera).
app: $(STAMP)
	$(BIN)/voila --no-browser --Voila.ip=127.0.0.1 --Voila.port=8866 apps/click_app.ipynb

demo: $(STAMP)
	$(BIN)/python -m rcm_edu demo --out click_demo.png

student: $(STAMP)
	$(BIN)/python -m rcm_edu student student

generate: $(STAMP)
	$(BIN)/python -m rcm_edu.symbolic

clean:
	rm -rf $(VENV) build *.egg-info
