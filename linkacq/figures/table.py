"""The tidy table of a figure's plotted data (``figN.csv``)."""

from __future__ import annotations

import csv
import math

import numpy as np

__all__ = ["COLUMNS", "Table"]

COLUMNS = ["panel", "series", "x", "y", "z", "y_lo", "y_hi", "trials", "failures"]
_NUM = COLUMNS[2:]


class Table:
    """A tidy table of plotted data: one row per point, columns :data:`COLUMNS`."""

    def __init__(self, rows: dict | None = None):
        self.cols = {c: [] for c in COLUMNS}
        if rows:
            for c in COLUMNS:
                self.cols[c] = list(rows[c])

    def __len__(self):
        return len(self.cols["x"])

    def add(self, series, x, y=math.nan, *, panel="", z=math.nan, y_lo=math.nan, y_hi=math.nan,
            trials=0, failures=0):
        """Append rows (scalars broadcast against the array arguments)."""
        arrs = np.broadcast_arrays(np.atleast_1d(np.asarray(x, float)),
                                   np.atleast_1d(np.asarray(y, float)),
                                   np.atleast_1d(np.asarray(z, float)),
                                   np.atleast_1d(np.asarray(y_lo, float)),
                                   np.atleast_1d(np.asarray(y_hi, float)),
                                   np.atleast_1d(np.asarray(trials, float)),
                                   np.atleast_1d(np.asarray(failures, float)))
        n = arrs[0].size
        self.cols["panel"] += [str(panel)] * n
        self.cols["series"] += [str(series)] * n
        for c, a in zip(_NUM, arrs):
            self.cols[c] += [float(v) for v in a.ravel()]
        return self

    def add_mc(self, series, x, res: dict, *, panel=""):
        """Append one Monte Carlo point (a :meth:`MCRunner.run` dict)."""
        return self.add(series, x, res["p"], panel=panel, y_lo=res["lo"], y_hi=res["hi"],
                        trials=res["trials"], failures=res["failures"])

    def series_names(self, panel=None) -> list[str]:
        seen = []
        for p, s in zip(self.cols["panel"], self.cols["series"]):
            if (panel is None or p == panel) and s not in seen:
                seen.append(s)
        return seen

    def panels(self) -> list[str]:
        return list(dict.fromkeys(self.cols["panel"]))

    def get(self, series, panel=None, sort=True) -> dict:
        """Columns of one series (numpy arrays), sorted by x unless ``sort=False``."""
        idx = [i for i, (p, s) in enumerate(zip(self.cols["panel"], self.cols["series"]))
               if s == series and (panel is None or p == panel)]
        out = {c: np.array([self.cols[c][i] for i in idx], float) for c in _NUM}
        if sort and idx:
            o = np.argsort(out["x"], kind="stable")
            out = {c: v[o] for c, v in out.items()}
        return out

    def has(self, series, panel=None) -> bool:
        return any(s == series and (panel is None or p == panel)
                   for p, s in zip(self.cols["panel"], self.cols["series"]))

    def copy(self) -> "Table":
        return Table({c: list(v) for c, v in self.cols.items()})

    def scale(self, series, factor, panel=None, columns=("y", "y_lo", "y_hi")) -> "Table":
        """A copy with ``columns`` of one series multiplied by ``factor`` (for tests/what-ifs)."""
        t = self.copy()
        for i, (p, s) in enumerate(zip(t.cols["panel"], t.cols["series"])):
            if s == series and (panel is None or p == panel):
                for c in columns:
                    t.cols[c][i] = t.cols[c][i] * factor
        return t

    def to_csv(self, path) -> None:
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            for i in range(len(self)):
                row = [self.cols["panel"][i], self.cols["series"][i]]
                for c in _NUM:
                    v = self.cols[c][i]
                    row.append("" if not math.isfinite(v) else repr(float(v)))
                w.writerow(row)

    @classmethod
    def from_csv(cls, path) -> "Table":
        t = cls()
        with open(path, newline="", encoding="utf-8") as fh:
            r = csv.DictReader(fh)
            if r.fieldnames != COLUMNS:
                raise ValueError(f"{path}: columns {r.fieldnames} are not {COLUMNS}")
            for row in r:
                t.cols["panel"].append(row["panel"])
                t.cols["series"].append(row["series"])
                for c in _NUM:
                    t.cols[c].append(float(row[c]) if row[c] != "" else math.nan)
        return t
