# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint format bench clean docs

$(PY):
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,distributed,fast,mavlink,vision,docs,ui]'
	# test oracle of flocking.quad's dynamics (needs only numpy/scipy, so no deps pulled)
	$(PY) -m pip install --quiet --no-deps rotorpy==3.0.0
	# Independent MAVLink clients the simulated vehicles are tested against (tests/sitl), and
	# MAVSDK's C++ server side, the vehicles the ground station is tested against.
	# MAVProxy without its declared GUI dependencies (vtk, opencv: hundreds of MB).
	$(PY) -m pip install --quiet --no-deps mavproxy==1.8.75 pyserial
	$(PY) -m pip install --quiet mavsdk==4.1.0 dronekit2==3.0.0
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/flocking demo --out out

test: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks docs/conf.py docs/_ext
	$(VENV)/bin/ruff format --check src tests benchmarks docs/conf.py docs/_ext
	$(VENV)/bin/mypy
	# in-process tests on every core (lockstep clocks: load-independent; the 20 slowest listed), then the few on the
	# wall clock (other processes, MAVSDK, MAVProxy) alone; exit code 5 (none selected) is fine
	$(PY) -m pytest -q -n auto -m 'not realtime' --durations=20 || [ $$? -eq 5 ]
	$(PY) -m pytest -q -p no:xdist -m 'realtime and not ardupilot' || [ $$? -eq 5 ]
	# ArduPilot SITL last: its fleets live for the whole session and would load the others
	# (docs/ardupilot.md; run after run: docs/results/ardupilot-suite.md)
	$(PY) -m pytest -q -p no:xdist -m ardupilot || [ $$? -eq 5 ]
	$(MAKE) docs SPHINXOPTS='-W --keep-going -q'

# The documentation site -> docs/_build/html (the reference pages are generated from the code).
SPHINXOPTS ?=
docs: $(STAMP)
	$(PY) -m sphinx -b html $(SPHINXOPTS) docs docs/_build/html

# Local shortcut: skip the slow behaviour suites (CI runs everything).
test-fast: $(STAMP)
	$(PY) -m pytest -q -n auto -m 'not slow and not realtime' || [ $$? -eq 5 ]
	$(PY) -m pytest -q -p no:xdist -m 'realtime and not slow' || [ $$? -eq 5 ]

# The static checks of `make test` alone: ruff (with pydocstyle on src/), the format, and mypy on
# the folders [tool.mypy] lists in pyproject.toml.
lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks docs/conf.py docs/_ext
	$(VENV)/bin/ruff format --check src tests benchmarks docs/conf.py docs/_ext
	$(VENV)/bin/mypy

format: $(STAMP)
	$(VENV)/bin/ruff format src tests benchmarks
	$(VENV)/bin/ruff check --fix src tests benchmarks

bench: $(STAMP)
	$(PY) benchmarks/bench_step.py
	$(PY) benchmarks/bench_quad.py
	$(PY) benchmarks/bench_formation.py

clean:
	rm -rf $(VENV) out build src/*.egg-info docs/_build docs/generated
