# The two commands of the README.  Both create or refresh .venv from PyPI on a fresh
# machine (Python 3.11 and the package registries are all they need).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test install reproduce bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): requirements.txt setup.py setup.cfg sommer_twin/interface/topics.py | $(PY)  # topics.py: the executables
	$(PY) -m pip install --quiet --upgrade pip 'setuptools>=70' wheel
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	$(VENV)/bin/sommer-twin warm
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/sommer-twin demo

test: $(STAMP)
	@$(PY) -m pytest -q --durations=15 tests; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "error: pytest collected no tests"; exit 1; fi; exit $$rc

reproduce: $(STAMP)
	$(VENV)/bin/sommer-twin reproduce --out out/reproduce

bench: $(STAMP)
	$(PY) bench/bench_kernel.py

clean:
	rm -rf $(VENV) out build install log *.egg-info
