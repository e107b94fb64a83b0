"""Shared output format of the paper reproductions (DESIGN.md §11)."""
from __future__ import annotations

import csv
import io
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

COLUMNS = ("paper", "quantity", "paper_value", "simulated_value", "unit", "status")


@dataclass(frozen=True)
class Row:
    """One line of ``reproduction.csv``.

    ``status`` is ``reproduced`` when the simulated value agrees with the printed one
    within ``rel_tol``/``abs_tol`` and ``differs`` otherwise; rows without a printed value
    (``paper_value=None``) are ``computed``. ``note`` explains a difference and goes into
    the report, not the CSV.
    """

    paper: str
    quantity: str
    paper_value: float | None
    simulated_value: float
    unit: str
    rel_tol: float = 0.05
    abs_tol: float = 0.0
    note: str = ""

    @property
    def status(self) -> str:
        if self.paper_value is None:
            return "computed"
        if not math.isfinite(self.simulated_value):
            return "differs"
        tol = max(self.abs_tol, self.rel_tol * abs(self.paper_value))
        return "reproduced" if abs(self.simulated_value - self.paper_value) <= tol else "differs"


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` whole or not at all (temp file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_reproduction(rows: list[Row], out_dir: Path) -> Path:
    """Write ``out_dir/reproduction.csv`` (columns :data:`COLUMNS`) and ``notes.md``."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(COLUMNS)
    for r in rows:
        pv = "" if r.paper_value is None else f"{r.paper_value:.6g}"
        w.writerow([r.paper, r.quantity, pv, f"{r.simulated_value:.6g}", r.unit, r.status])
    out = Path(out_dir) / "reproduction.csv"
    atomic_write_text(out, buf.getvalue())
    notes = ["# Reproduction notes", ""]
    for r in rows:
        if r.note:
            notes.append(f"- **{r.paper} / {r.quantity}** ({r.status}): {r.note}")
    atomic_write_text(Path(out_dir) / "notes.md", "\n".join(notes) + "\n")
    return out
