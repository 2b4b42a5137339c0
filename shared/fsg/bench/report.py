"""Small output helpers of the benchmarks: Markdown tables, JSON files, machine description."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path


def markdown_table(headers: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(str(h) for h in headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def print_table(headers: list[str], rows: list[list]) -> str:
    text = markdown_table(headers, rows)
    print(text, flush=True)
    return text


def machine() -> dict:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "system": platform.platform()}


def write_json(path: str | Path, data: dict) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    data = {**data, "machine": machine()}
    p.write_text(json.dumps(data, indent=2, default=float))
    return p
