# The two commands a new user needs (README.md):
#   make demo   set up (once) and run the whole pipeline on the embedded default models
#   make test   set up (once) and run the test suite
SHELL := /bin/bash
.PHONY: setup demo test build clean

setup:
	scripts/setup.sh

demo: setup
	. ./env.sh && python scripts/demo.py $(DEMO_ARGS)

# two pytest-xdist workers, a test file per worker at a time (a file's tests keep their order)
test: setup
	. ./env.sh && GMD_ROS_REQUIRE_ROS=1 python -m pytest -q -n 2 --dist loadfile $(PYTEST_ARGS)

clean:
	rm -rf build install env.sh
