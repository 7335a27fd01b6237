# The two commands of the README: `make demo` (main job) and `make test` (the test suite).
.PHONY: setup demo test lint clean default-onnx

setup: .venv/.setup-done

.venv/.setup-done: requirements.txt setup.py setup.cfg scripts/setup_env.sh
	bash scripts/setup_env.sh
	touch $@

demo: setup
	bash scripts/demo.sh

test: setup
	.venv/bin/python -m pytest test

# The bundled default model as ONNX graphs (the torch-free inference path); run after changing
# siamsa_core/weights/default.pt or the exporter. test/siamsa_core/test_bundled.py checks them.
default-onnx: setup
	rm -rf siamsa_core/weights/default_onnx
	.venv/bin/python -m siamsa_core.cli export --checkpoint siamsa_core/weights/default.pt \
	    --threads 1 --out siamsa_core/weights/default_onnx

lint: setup
	.venv/bin/python -m flake8 siamsa_core siamsa_ros test
	.venv/bin/ament_pep257 siamsa_ros --convention google --add-ignore D105 D107

clean:
	rm -rf .venv results build *.egg-info
