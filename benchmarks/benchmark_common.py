"""What the benchmark scripts share: JSON-line output and the machine description."""

from __future__ import annotations

import json
import os
import platform
from typing import Any


def emit(**record: Any) -> None:
    """Print one JSON line."""
    print(json.dumps(record), flush=True)


def cpu_model() -> str:
    """The CPU model name from /proc/cpuinfo (or platform.processor())."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def machine_info(**extra: Any) -> dict[str, Any]:
    """The ``machine`` record: CPU, cores, pinning, platform, Python, plus ``extra``."""
    return {
        "benchmark": "machine", "cpu": cpu_model(), "logical_cpus": os.cpu_count(),
        "pinned_to_cpu": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
        else None,
        "platform": platform.platform(), "python": platform.python_version(), **extra,
    }
