"""Deployment: ONNX export, int8 quantisation, ONNX Runtime / OpenVINO backends, the backend
factory and the speed benchmark."""
