"""fsg_tools: the tools of the cell, above both services (docs/architecture.md).

`fsg demo` (demo.py), the benchmarks (bench/), the in-process cell of the benchmarks (sim_cell.py)
and its in-process executor (inprocess_executor.py). Each may import the core (`fsg`) and both
services (`fsg_inference`, `fsg_executor`); nothing below imports a tool.
"""
