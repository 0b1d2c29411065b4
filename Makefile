# fgnlos: two commands do all set-up on a fresh machine (README):
#   make demo   - creates .venv, runs the built-in simulated drives
#   make test   - creates .venv, runs the test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test bench real clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@# open3d needs Debian's libusb-1.0-0: install it when root, else say what to install
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then \
	  if [ "$$(id -u)" = "0" ]; then (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null) || echo "warning: could not install libusb-1.0-0"; \
	  else echo "open3d needs the Debian package libusb-1.0-0: run 'sudo apt-get install libusb-1.0-0'"; fi; fi
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	@touch $(STAMP)

demo: install
	$(BIN)/fgnlos demo --out runs/demo

# two pytest-xdist workers (the 2-core machine), tests handed out as workers free up;
# the 15 slowest tests are printed at the end (CI log)
test: install
	$(BIN)/python -m pytest -p no:cacheprovider -n 2 --dist worksteal --durations=15 tests

bench: install
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

real: install
	$(BIN)/fgnlos run configs/urbannav_tst_20190428.yaml --out runs/urbannav_tst_20190428

clean:
	rm -rf $(VENV) runs
