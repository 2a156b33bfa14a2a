"""Run-time models: ONNX files plus a JSON manifest each, run with ONNX Runtime (never unpickled)."""
