# Two commands do all the set-up: `make lab` opens the course, `make test` passes every test.
# Both create .venv (Python 3.11, for pybullet's wheel) and install the pinned stack if needed.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install lab test bench app demo generate student clean

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -c 'import sys; v = "%d.%d" % sys.version_info[:2]; sys.exit(v != "3.11" and \
	  f"rcm_edu needs Python 3.11 (pybullet 3.2.7 has wheels for 3.11 only), $(PYTHON) is {v}: make PYTHON=python3.11 ...")'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet pip==26.3
	$(BIN)/python -m pip install --quiet -c constraints.txt -e ".[test]"
	touch $@

install: $(STAMP)

lab: $(STAMP)
	$(BIN)/jupyter lab --no-browser --ip=127.0.0.1 --ServerApp.root_dir=notebooks $(if $(filter 0,$(shell id -u)),--allow-root)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -m "not slow"

bench: $(STAMP)
	$(BIN)/python -m benchmarks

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
	rm -rf $(VENV) build *.egg-info
