"""Closed-loop benchmarks (Table I grasping, clutter, Table II height) and the service's latency
(serve_bench); `fsg bench ...` (cli.py). The offline model benchmark is the core's fsg.bench.model_bench."""
