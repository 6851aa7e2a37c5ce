# neuromap: `make demo` runs the whole story on the built-in synthetic recording,
# `make test` runs the test suite; both do all set-up first (a .venv in this checkout).
VENV ?= .venv
PY := $(VENV)/bin/python
DEMO_OUT ?= reports

.PHONY: setup demo test bench fuzz clean

setup:
	./scripts/setup.sh

demo: setup
	$(PY) -m neuromap demo --out $(DEMO_OUT)

test: setup
	$(PY) -m pytest -q tests

# a fuzzing campaign over every reader and the model/profile loaders (minutes; not in `make test`):
# prints the inputs tried and any crash (kept in fuzz-crashes/); FUZZ_MINUTES=5 by default
FUZZ_MINUTES ?= 5
fuzz: setup
	$(PY) scripts/fuzz.py --minutes $(FUZZ_MINUTES)

bench: setup
	$(PY) -m pytest -q benchmarks --benchmark-only --benchmark-columns=min,median,max,rounds

clean:
	rm -rf $(VENV) build *.egg-info
