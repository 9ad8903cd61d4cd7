# Quick start: `make demo` renders the built-in Cornell box; `make test` runs the suite.
VENV ?= .venv
PY := $(VENV)/bin/python
# glibc allocator settings that keep large numpy/torch buffers mapped (see README, "Performance").
export GLIBC_TUNABLES := glibc.malloc.mmap_threshold=4294967296:glibc.malloc.trim_threshold=4294967296

.PHONY: setup demo test lint bench clean

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $@

# Headless Chromium for the compare report's screenshot test (Debian's package; the test fails,
# naming this target, when it is missing).
CHROMIUM ?= /usr/bin/chromium
$(CHROMIUM):
	apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null

setup: $(VENV)/.installed

demo: setup
	$(VENV)/bin/nlnrc-style render cornell-box --spp 64

test: setup $(CHROMIUM)
	$(PY) -m pytest -q

lint: setup
	$(VENV)/bin/ruff check nlnrc_style cache training tests benchmarks

bench: setup
	$(PY) benchmarks/bench_cornell.py

clean:
	rm -rf $(VENV) runs .pytest_cache
