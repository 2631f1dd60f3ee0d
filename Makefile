# Everything runs inside the project environment (scripts/env.sh) after scripts/bootstrap.sh,
# which is fast when nothing changed.
SHELL := /bin/bash
ENV := source scripts/env.sh &&
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: venv build lint test demo bench clean distclean

venv build:
	@scripts/bootstrap.sh

# ruff (pyflakes, import order, bugbear, line length, annotations in the core) over all Python
# code, then mypy over the core package; settings in pyproject.toml
LINT_PATHS := src tests bench scripts
lint: build
	@$(ENV) ruff check $(LINT_PATHS) && mypy

test: build lint  # pytest's "no tests collected" (exit 5) is not a failure while tests/ is empty
	@if [ ! -d tests ]; then echo "no tests/ directory: nothing to test"; exit 0; fi; \
	 $(ENV) { pytest -q tests; rc=$$?; [ $$rc -eq 5 ] && rc=0; exit $$rc; }

demo: build
	@$(ENV) store-rig demo

bench: build
	@if [ -f bench/run_all.sh ]; then $(ENV) bash bench/run_all.sh; \
	 else echo "bench/run_all.sh not present: nothing to run"; fi

clean:  # build outputs and logs; keeps .venv
	rm -rf ros_ws/build ros_ws/install ros_ws/log log .pytest_cache .ruff_cache .mypy_cache .venv/.stamps/build
	find src tests -name __pycache__ -prune -exec rm -rf {} + 2>/dev/null || true
	rm -rf src/*.egg-info

distclean: clean
	rm -rf .venv
