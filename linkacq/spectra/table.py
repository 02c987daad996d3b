"""Tabulated spectra (log–log interpolated PSD tables) and the PSD CSV reader (see
:mod:`linkacq.spectra`)."""

from __future__ import annotations

import math
import os
import re
from typing import Any

import numpy as np
from scipy import special

from .base import (
    LINEAR_RTOL, Spectrum, TABLE_F_MAX, TABLE_F_MIN, _PSD_UNIT, _check_freq_array,
    _check_sided, _fmt, _geometric_pieces, _out, _side_factor,
)

class TabulatedSpectrum(Spectrum):
    """PSD given at points, interpolated log–log, zero outside ``[f[0], f[-1]]``.

    Between neighbouring points the PSD is a power law (linear in ``log f``, ``log S``).  A
    segment that starts at ``f = 0`` or has a zero PSD at either end is interpolated
    *linearly* in ``f`` and ``S`` instead (log–log is undefined there).  The variance integrates
    the interpolant exactly; the autocovariance is numerical (error ``<= 1e-6·C(0)`` at any τ).

    Parameters
    ----------
    f : array_like, shape (n,)
        Frequencies [Hz], ``n >= 2``, finite, ``>= 0``, strictly increasing.
    psd : array_like, shape (n,)
        PSD [µrad²/Hz] at ``f``, finite, ``>= 0``, not all zero.
    sided : {"one", "two"}, optional
        Sidedness of ``psd``; default ``"one"``.

    Raises
    ------
    ValueError
        Naming the offending array, index and value.
    """

    shape = "tabulated"

    def __init__(self, f: Any, psd: Any, sided: str = "one") -> None:
        self._sided = _check_sided(sided)
        fa = self._as_1d("f", f)
        pa = self._as_1d("psd", psd)
        if fa.size != pa.size:
            raise ValueError(f"f and psd must have the same length, got {fa.size} and {pa.size}")
        if fa.size < 2:
            raise ValueError(f"f has {fa.size} point(s): a table needs at least 2")
        for name, arr, unit in (("f", fa, "Hz"), ("psd", pa, _PSD_UNIT)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                i = bad[0]
                raise ValueError(f"{name}[{i}] = {_fmt(arr[i])} {unit} is not finite")
            bad = np.flatnonzero(arr < 0)
            if bad.size:
                i = bad[0]
                raise ValueError(f"{name}[{i}] = {_fmt(arr[i])} {unit} is out of range: must be >= 0 {unit}")
        bad = np.flatnonzero(((fa > 0) & (fa < TABLE_F_MIN)) | (fa > TABLE_F_MAX))
        if bad.size:
            i = bad[0]
            raise ValueError(f"f[{i}] = {_fmt(fa[i])} Hz is out of range: table frequencies must "
                             f"be 0 or in [{_fmt(TABLE_F_MIN)}, {_fmt(TABLE_F_MAX)}] Hz")
        bad = np.flatnonzero(np.diff(fa) <= 0)
        if bad.size:
            i = bad[0] + 1
            raise ValueError(f"f[{i}] = {_fmt(fa[i])} Hz is not greater than f[{i - 1}] = "
                             f"{_fmt(fa[i - 1])} Hz: f must be strictly increasing")
        if not np.any(pa > 0):
            raise ValueError("psd is zero everywhere: the table must hold some power")
        self._f_in = fa
        self._p_in = pa
        self._f = fa
        with np.errstate(over="ignore"):
            self._s = _side_factor(sided) * pa
        bad = np.flatnonzero(~np.isfinite(self._s))
        if bad.size:
            i = bad[0]
            raise ValueError(f"psd[{i}] = {_fmt(pa[i])} {_PSD_UNIT} is too large: its one-sided "
                             f"value overflows double precision (allowed < "
                             f"{_fmt(np.finfo(float).max / _side_factor(sided))} {_PSD_UNIT})")
        s0, s1 = self._s[:-1], self._s[1:]
        f0, f1 = self._f[:-1], self._f[1:]
        self._is_log = (f0 > 0) & (s0 > 0) & (s1 > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            alpha = np.log(s1 / s0) / np.log(f1 / f0)
        self._alpha = np.where(self._is_log, alpha, 0.0)
        self._slope = (s1 - s0) / (f1 - f0)
        with np.errstate(over="ignore", invalid="ignore"):
            self._cum = np.concatenate([[0.0], np.cumsum(self._segment_integral(np.arange(f0.size), f1))])
        if not np.all(np.isfinite(self._cum)):
            raise ValueError(f"psd: the table's total power (variance) overflows double precision "
                             f"(PSD up to {_fmt(float(pa.max()))} {_PSD_UNIT} over "
                             f"{_fmt(float(fa[-1] - fa[0]))} Hz)")

    @staticmethod
    def _as_1d(name: str, x: Any) -> np.ndarray:
        try:
            a = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a 1-D array of numbers, got {x!r}") from None
        if a.ndim != 1:
            raise ValueError(f"{name} must be 1-D, got an array of shape {a.shape}")
        return a

    f = property(lambda self: self._f_in.copy(), doc="Table frequencies [Hz].")
    psd_table = property(lambda self: self._p_in.copy(), doc="Table PSD [µrad²/Hz] (stated sidedness).")
    sided = property(lambda self: self._sided, doc="Sidedness of the table PSD.")

    @property
    def f_max(self) -> float:
        return float(self._f[-1])

    def _segment_integral(self, i: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``∫_{f_i}^{x} S₁ df`` of the interpolant for ``f_i <= x <= f_{i+1}``."""
        f0 = self._f[i]
        s0 = self._s[i]
        d = x - f0
        lin = s0 * d + 0.5 * self._slope[i] * d * d
        with np.errstate(divide="ignore", invalid="ignore"):
            log_r = np.log(np.where(self._is_log[i], x / np.where(f0 > 0, f0, 1.0), 1.0))
        law = s0 * f0 * log_r * special.exprel((self._alpha[i] + 1.0) * log_r)
        return np.where(self._is_log[i], law, lin)

    def _locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        inside = (x >= self._f[0]) & (x <= self._f[-1])
        i = np.clip(np.searchsorted(self._f, x, side="right") - 1, 0, self._f.size - 2)
        return i, inside

    def psd(self, f: Any) -> Any:
        x = np.abs(np.asarray(f, dtype=float))
        i, inside = self._locate(x)
        f0 = self._f[i]
        s0 = self._s[i]
        lin = s0 + self._slope[i] * (x - f0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            law = s0 * np.exp(self._alpha[i] * np.log(x / np.where(f0 > 0, f0, 1.0)))
        val = np.where(self._is_log[i], law, lin)
        return _out(np.where(inside, val, 0.0))

    def variance(self, f_max: Any = np.inf) -> Any:
        fm = _check_freq_array("f_max", f_max)
        x = np.clip(fm, self._f[0], self._f[-1])
        i, _ = self._locate(x)
        return _out(self._cum[i] + self._segment_integral(i, x))

    def _pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        # built once per table: each autocovariance call asked for them again (a 1,000-row
        # table rebuilt 90,000 geometric pieces per Monte Carlo block)
        cached = self.__dict__.get("_pieces_cache")
        if cached is not None:
            return cached
        parts = []
        for i in range(self._f.size - 1):
            f0, f1, s0, s1 = self._f[i], self._f[i + 1], self._s[i], self._s[i + 1]
            if self._is_log[i]:
                parts.append(_geometric_pieces(f0, f1, s0, self._alpha[i], LINEAR_RTOL))
            elif s0 > 0 or s1 > 0:
                parts.append((np.array([f0]), np.array([f1]), np.array([s0]), np.array([s1])))
        out = tuple(np.concatenate([p[k] for p in parts]) for k in range(4))
        self.__dict__["_pieces_cache"] = out
        return out  # type: ignore[return-value]

    def _smooth_breaks(self) -> np.ndarray:
        """The table's frequencies [Hz]: between them S₁ is one power law or linear (convex or
        concave), as :mod:`linkacq.spectra.lattice` requires for its error bound."""
        return self._f

    def _params(self) -> dict[str, Any]:
        return {"f": self._f_in.tolist(), "psd": self._p_in.tolist(), "sided": self._sided}

    def _scaled(self, k: float) -> TabulatedSpectrum:
        return TabulatedSpectrum(self._f_in, self._p_in * k * k, self._sided)


# --------------------------------------------------------------------------------------------
# CSV input
# --------------------------------------------------------------------------------------------
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^[+-]?(inf|nan)$", re.IGNORECASE)


def parse_psd_csv(text: str, source: str = "<text>") -> tuple[np.ndarray, np.ndarray]:
    """Parse two-column PSD text into ``(f [Hz], psd [µrad²/Hz])`` arrays.

    Format: one ``f, psd`` pair per line, separated by a comma, semicolon, tab or spaces;
    ``#`` starts a comment (whole line or trailing); blank lines are ignored; the first
    non-comment line may be a header (any non-numeric text).

    Raises
    ------
    ValueError
        With ``source`` and the 1-based line number for a malformed row (non-numeric field,
        wrong number of columns, non-finite or negative value, f not strictly increasing), or
        when there are fewer than 2 data rows.
    """
    fs: list[float] = []
    ps: list[float] = []
    lines: list[int] = []
    seen_row = False
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if "," in line:
            fields = [x.strip() for x in line.split(",")]
        elif ";" in line:
            fields = [x.strip() for x in line.split(";")]
        else:
            fields = line.split()
        numeric = [bool(_NUMBER.match(x)) for x in fields]
        if not seen_row and not any(numeric):
            seen_row = True  # header line
            continue
        seen_row = True
        if len(fields) != 2:
            raise ValueError(f"{source}, line {lineno}: expected 2 columns (f [Hz], PSD "
                             f"[{_PSD_UNIT}]), got {len(fields)}: {raw.strip()!r}")
        for name, x, ok in zip(("f", "PSD"), fields, numeric):
            if not ok:
                raise ValueError(f"{source}, line {lineno}: {name} = {x!r} is not a number")
        fv, pv = float(fields[0]), float(fields[1])
        for name, v, unit in (("f", fv, "Hz"), ("PSD", pv, _PSD_UNIT)):
            if not math.isfinite(v):
                raise ValueError(f"{source}, line {lineno}: {name} = {_fmt(v)} {unit} is not finite")
            if v < 0:
                raise ValueError(f"{source}, line {lineno}: {name} = {_fmt(v)} {unit} is out of "
                                 f"range: must be >= 0 {unit}")
        if fs and fv <= fs[-1]:
            raise ValueError(f"{source}, line {lineno}: f = {_fmt(fv)} Hz is not greater than "
                             f"f = {_fmt(fs[-1])} Hz on line {lines[-1]}: f must be strictly increasing")
        fs.append(fv)
        ps.append(pv)
        lines.append(lineno)
    if not fs:
        raise ValueError(f"{source}: no data rows (expected lines 'f [Hz], PSD [{_PSD_UNIT}]')")
    if len(fs) < 2:
        raise ValueError(f"{source}: only 1 data row (line {lines[0]}): a PSD table needs at least 2")
    return np.array(fs), np.array(ps)


def load_psd_csv(path_or_text: Any, sided: str = "one") -> TabulatedSpectrum:
    """Load a two-column PSD table (``f [Hz], PSD [µrad²/Hz]``) as a :class:`TabulatedSpectrum`.

    Parameters
    ----------
    path_or_text : str, os.PathLike or file-like
        A path to a file, an open text file, or the CSV text itself (a ``str`` that is not an
        existing file and contains a line break is taken as text; any other is a missing
        file, even with a comma in it).
    sided : {"one", "two"}, optional
        Sidedness of the PSD column; default ``"one"``.

    Returns
    -------
    TabulatedSpectrum

    Raises
    ------
    ValueError
        Malformed content (with line number, see :func:`parse_psd_csv`) or a table that
        :class:`TabulatedSpectrum` refuses (e.g. all-zero PSD).
    FileNotFoundError
        If a path is given that does not exist.
    """
    _check_sided(sided)
    if hasattr(path_or_text, "read"):
        text = path_or_text.read()
        source = getattr(path_or_text, "name", "<file>")
    elif isinstance(path_or_text, os.PathLike):
        source = os.fspath(path_or_text)
        with open(source, encoding="utf-8-sig") as fh:
            text = fh.read()
    elif isinstance(path_or_text, str):
        if os.path.isfile(path_or_text):
            source = path_or_text
            with open(source, encoding="utf-8-sig") as fh:
                text = fh.read()
        elif "\n" in path_or_text:  # a table needs >= 2 rows: text always has a line break
            text, source = path_or_text, "<text>"
        else:
            raise FileNotFoundError(f"PSD file {path_or_text!r} does not exist")
    else:
        raise ValueError(f"path_or_text must be a path, a file or CSV text, got {type(path_or_text).__name__}")
    f, psd = parse_psd_csv(text, str(source))
    try:
        return TabulatedSpectrum(f, psd, sided=sided)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None
