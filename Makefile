# One entry point: `make setup` (idempotent), `make test`, `make demo`, `make bench`.
# `make test-unit`: the tests without DDS/colcon (under a minute); `make docs`: docs/parameters.md from the schema.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.setup-stamp

.PHONY: setup browser test test-unit test-integration docs demo bench clean
setup: $(STAMP)

# Headless Chromium for test/test_console_browser.py (Debian packages; nothing downloads a
# browser at run time). Installs only when /usr/bin/chromedriver is missing, and needs root.
browser:
	@if [ ! -x /usr/bin/chromedriver ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium chromium-driver; \
	  else echo "make browser: /usr/bin/chromedriver missing; as root: apt-get install chromium chromium-driver"; fi; \
	fi

$(STAMP): requirements.txt requirements.lock setup.py setup.cfg package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt -c requirements.lock
	$(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	# setup.cfg puts console scripts in lib/suture_perception (where `ros2 run` looks); link them onto PATH
	for s in $(VENV)/lib/suture_perception/*; do ln -sf "$$(realpath $$s)" $(VENV)/bin/; done
	touch $(STAMP)

test: setup
	$(PY) -m pytest -q test

test-unit: setup
	$(PY) -m pytest -q -m unit test

test-integration: setup
	$(PY) -m pytest -q -m integration test

docs: setup
	$(PY) scripts/gen_param_docs.py

demo: setup
	$(PY) -m suture_perception.tools.demo --out demo_out

bench: setup
	$(PY) benchmarks/bench_left.py --count 20
	$(PY) benchmarks/bench_stereo.py --count 20
	$(PY) benchmarks/bench_cli.py --count 5 --cache .bench_cache
	$(PY) benchmarks/bench_node.py
	$(PY) benchmarks/bench_scale.py --count 10 --cache .bench_cache
	$(PY) benchmarks/bench_robustness.py --count 5 --cache .bench_cache
	$(PY) benchmarks/bench_false_clicks.py --cache .bench_cache
	$(PY) benchmarks/bench_clicks.py --cache .bench_cache
	$(PY) benchmarks/bench_rig.py --cache .bench_cache
	$(PY) benchmarks/bench_verify.py --count 10 --cache .bench_cache
	$(PY) benchmarks/bench_console.py

clean:
	rm -rf $(VENV) build install log *.egg-info demo_out
