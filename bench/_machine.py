"""What every benchmark prints about the machine it ran on."""

from __future__ import annotations

import os
import platform

import torch


def cpu_name() -> str:
    """The CPU model from /proc/cpuinfo (or the platform's best guess)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_line(threads: int) -> str:
    """``<cpu>, <n> cores, torch <v>, torchrl <v>, threads=<t>`` (+ the GPU when one is visible)."""
    import torchrl

    gpu = f", GPU {torch.cuda.get_device_name()}" if torch.cuda.is_available() else ""
    return (f"{cpu_name()}, {os.cpu_count()} cores, torch {torch.__version__}, torchrl {torchrl.__version__}, "
            f"threads={threads}{gpu}")
