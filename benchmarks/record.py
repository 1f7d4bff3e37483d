"""``--record FILE``: append one benchmark result as a row of a CSV file (only when asked).

Columns (:data:`COLUMNS`): the UTC date and time, the commit of the checkout (``+dirty`` with uncommitted
changes), the machine (CPU model, core count, GPU if one ran), the benchmark, the command line, a one-line
summary of the headline numbers and the whole result as JSON. A new file gets the header first; an
existing one must have the same header (so rows of different layouts never mix). ``benchmarks/README.md``
keeps the curated tables; the CSV is the raw log they can be copied from.
"""

from __future__ import annotations

import csv
import datetime
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any

from curiosity_replay.experiments.results import cpu_model

COLUMNS = ("date_utc", "commit", "machine", "bench", "command", "summary", "result")
_ROOT = Path(__file__).resolve().parent.parent


def commit() -> str:
    """Short commit of the repository holding this file, ``+dirty`` if it has uncommitted changes;
    ``unknown`` where git or the repository is not available."""
    try:
        head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=_ROOT, capture_output=True,
                              text=True, check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=_ROOT,
                               capture_output=True, text=True, check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def machine(device: str = "cpu") -> str:
    """CPU model and logical core count, plus the GPU's name when ``device`` is a CUDA device."""
    text = f"{cpu_model()}, {os.cpu_count()} cores"
    if device.startswith("cuda"):
        import torch

        text += f", {torch.cuda.get_device_name(torch.device(device))}"
    return text


def append(path: str | os.PathLike[str], bench: str, argv: list[str], summary: str, result: dict[str, Any],
           device: str = "cpu") -> Path:
    """Append one row for ``bench`` run as ``python -m benchmarks <bench> <argv>``; return the file's path.

    Raises:
        ValueError: the file exists with a header other than :data:`COLUMNS` (choose another file).
    """
    path = Path(path)
    new = not path.exists() or path.stat().st_size == 0
    if not new:
        with path.open(newline="") as f:
            header = next(csv.reader(f), [])
        if tuple(header) != COLUMNS:
            raise ValueError(f"--record {path}: its header is {header}, not {list(COLUMNS)}; "
                             "record into a new file or one written by --record")
    path.parent.mkdir(parents=True, exist_ok=True)
    row = {
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M:%S"),
        "commit": commit(), "machine": machine(device), "bench": bench,
        "command": shlex.join(["python", "-m", "benchmarks", bench, *argv]), "summary": summary,
        "result": json.dumps(result, sort_keys=True),
    }
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        if new:
            writer.writeheader()
        writer.writerow(row)
    print(f"recorded to {path}", file=sys.stderr)
    return path
