"""Deployment stack: ONNX export, the LCP state protocol, a baseline transport, the 50 Hz runtime and its
command sinks (LCP UDP, MAVLink), failsafe and telemetry."""
