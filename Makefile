# The two commands of the README: `make demo` (main job) and `make test` (the test suite).
.PHONY: setup demo test lint clean

setup: .venv/.setup-done

.venv/.setup-done: requirements.txt setup.py setup.cfg scripts/setup_env.sh
	bash scripts/setup_env.sh
	touch $@

demo: setup
	bash scripts/demo.sh

test: setup
	.venv/bin/python -m pytest test

lint: setup
	.venv/bin/python -m flake8 siamsa_core siamsa_ros test
	.venv/bin/ament_pep257 siamsa_ros --convention google --add-ignore D105 D107

clean:
	rm -rf .venv results build *.egg-info
