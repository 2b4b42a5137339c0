"""The offline model benchmark (model_bench: latency, parity, int8 accuracy of the ONNX files) and
the writers of every benchmark's report (report). The closed-loop benchmarks, which run the
services, are tools: fsg_tools.bench (docs/architecture.md)."""
