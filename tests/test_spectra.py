"""Tests for linkacq.spectra: shapes, variances, Wiener–Khinchin autocovariances, I/O."""

import itertools
import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from linkacq.spectra import (
    BLWGN,
    Lorentzian,
    PowerLaw,
    Spectrum,
    SumSpectrum,
    TabulatedSpectrum,
    load_psd_csv,
)

TABLE_F = np.array([0.0, 0.01, 0.05, 0.2, 0.5, 1.0, 2.0, 3.0])
TABLE_P = np.array([40.0, 40.0, 35.0, 10.0, 0.0, 2.0, 0.5, 0.1])


def examples():
    """One instance of every shape (two-sided inputs, as in the paper presets)."""
    return {
        "blwgn": BLWGN(124.0, 0.05),
        "lorentzian": Lorentzian(12.65, 1.0),
        "power_law": PowerLaw(10.0, 2.0, 0.02, 5.0),
        "tabulated": TabulatedSpectrum(TABLE_F, TABLE_P),
        "sum": BLWGN(3.0, 0.5) + PowerLaw(2.0, 1.0, 0.1, 2.0, f_ref=1.0),
    }


def quad_variance(s, f_max):
    """Reference ∫0^f_max S1 df by adaptive quadrature, split at the known kinks."""
    kinks = [0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 3.0, 5.0]
    edges = sorted({k for k in kinks if k < f_max} | {f_max})
    return sum(integrate.quad(s.psd, a, b, limit=200, epsabs=0)[0] for a, b in itertools.pairwise(edges))


def quad_autocov(s, tau):
    """Reference C(τ) = ∫0^∞ S1 cos(2π f τ) df with QUADPACK's cosine weight (QAWO / QAWF)."""
    w = 2.0 * np.pi * tau
    if math.isinf(s.f_max):
        return integrate.quad(s.psd, 0.0, np.inf, weight="cos", wvar=w, limlst=200)[0]
    kinks = [0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 3.0, 5.0]
    edges = sorted({k for k in kinks if k < s.f_max} | {s.f_max})
    return sum(integrate.quad(s.psd, a, b, weight="cos", wvar=w, limit=400)[0]
               for a, b in itertools.pairwise(edges))


# ----------------------------------------------------------------------------- paper checks
def test_paper_sec54_fmin_rms_equals_beam_diameter():
    # Sec. 5.4: f_min = 0.8 Hz (2-dof, 150 µrad/√Hz) and 0.4 Hz (1-dof, 300 µrad/√Hz) are where
    # RMS = 2 R_d = 270 µrad; only σ²_axis = 2 A² f_cut (two-sided levels) reproduces both.
    two_dof = BLWGN(lsd=150.0, f_cut=0.8, sided="two")
    one_dof = BLWGN(lsd=300.0, f_cut=0.4, sided="two")
    assert two_dof.rms(dof=2) == pytest.approx(math.sqrt(2 * 2 * 150**2 * 0.8))
    assert math.sqrt(2) * two_dof.rms() == pytest.approx(268.33, abs=0.01)
    assert one_dof.rms() == pytest.approx(268.33, abs=0.01)
    assert two_dof.rms(dof=2) == pytest.approx(270.0, rel=0.01)
    assert one_dof.rms() == pytest.approx(270.0, rel=0.01)


def test_lorentzian_eq10_paper_numbers():
    # Sec. 4.1: ρ(T_rev = 0.164 s) ≈ 36 % for f_r = 1 Hz (Eq. 10).
    rho = Lorentzian(math.sqrt(160.0), 1.0).autocorrelation(0.164)
    assert rho == pytest.approx(0.357, abs=0.002)


def test_sidedness_factor_two():
    f = np.linspace(0.0, 4.0, 41)
    pairs = [
        (BLWGN(5.0, 1.0, "two"), BLWGN(5.0, 1.0, "one")),
        (Lorentzian(5.0, 1.0, "two"), Lorentzian(5.0, 1.0, "one")),
        (PowerLaw(5.0, 1.5, 0.1, 3.0, "two"), PowerLaw(5.0, 1.5, 0.1, 3.0, "one")),
        (TabulatedSpectrum(TABLE_F, TABLE_P, "two"), TabulatedSpectrum(TABLE_F, TABLE_P, "one")),
    ]
    for two, one in pairs:
        np.testing.assert_allclose(two.psd(f), 2.0 * one.psd(f))
        assert two.variance() == pytest.approx(2.0 * one.variance())
        np.testing.assert_allclose(two.autocovariance([0.0, 0.3]), 2.0 * one.autocovariance([0.0, 0.3]))
    assert BLWGN(5.0, 1.0).psd(0.5) == pytest.approx(50.0)


# ----------------------------------------------------------------------------- variance
@pytest.mark.parametrize("name", list(examples()))
@pytest.mark.parametrize("f_max", [0.015, 0.3, 1.7, np.inf])
def test_variance_matches_quad(name, f_max):
    s = examples()[name]
    assert s.variance(f_max) == pytest.approx(quad_variance(s, f_max), rel=1e-7, abs=1e-12)


@pytest.mark.parametrize("exponent", [-1.0, 0.0, 0.5, 1.0, 2.0, 3.5])
def test_powerlaw_variance_matches_quad(exponent):
    s = PowerLaw(7.0, exponent, 0.05, 4.0, sided="one", f_ref=0.3)
    for fm in (0.02, 0.05, 1.0, 4.0, 10.0):
        ref = integrate.quad(s.psd, 0.0, min(fm, 4.0), points=[0.05], limit=200)[0]
        assert s.variance(fm) == pytest.approx(ref, rel=1e-9)


def test_closed_forms():
    b = BLWGN(10.0, 2.0, sided="one")
    assert b.variance() == pytest.approx(200.0)
    assert b.variance(1.0) == pytest.approx(100.0)
    lo = Lorentzian(10.0, 2.0, sided="one")
    assert lo.variance() == pytest.approx(100.0 * 2.0 * math.pi / 2)
    assert lo.variance(2.0) == pytest.approx(lo.variance() / 2)
    assert lo.f_max == math.inf
    assert lo.bandwidth(0.5) == pytest.approx(2.0)
    # generic bandwidth (root finding) agrees with the closed form
    assert Spectrum.bandwidth(lo, 0.9) == pytest.approx(lo.bandwidth(0.9), rel=1e-9)
    assert lo.variance(lo.bandwidth()) == pytest.approx((1 - 1e-6) * lo.variance())
    assert b.bandwidth(0.25) == pytest.approx(0.5)
    assert b.bandwidth(1.0) == 2.0


def test_vectorised_shapes():
    for s in examples().values():
        fm = np.array([[0.0, 0.1], [1.0, np.inf]])
        assert np.shape(s.variance(fm)) == (2, 2)
        assert np.all(np.diff(s.variance(fm).ravel()) >= 0)
        assert np.shape(s.rms(fm)) == (2, 2)
        tau = np.linspace(-2.0, 2.0, 12).reshape(3, 4)
        c = s.autocovariance(tau)
        assert c.shape == (3, 4)
        np.testing.assert_allclose(c, s.autocovariance(-tau))  # even in τ
        assert np.shape(s.psd(fm[:, :1])) == (2, 1)
        np.testing.assert_allclose(s.psd([-0.3, -1.2]), s.psd([0.3, 1.2]))  # negative f → |f|
        assert np.isscalar(s.variance(1.0)) and np.isscalar(s.autocovariance(0.5))


# ----------------------------------------------------------------------------- autocovariance
@pytest.mark.parametrize("name", list(examples()))
def test_autocovariance_matches_quad_cos(name):
    s = examples()[name]
    c0 = s.variance()
    assert s.autocovariance(0.0) == pytest.approx(c0, rel=2e-6)
    for tau in (0.13, 0.7, 3.3, 21.0):
        assert abs(s.autocovariance(tau) - quad_autocov(s, tau)) < 1e-5 * c0, tau


@pytest.mark.parametrize("name", list(examples()))
def test_rho0_is_one(name):
    s = examples()[name]
    assert s.autocorrelation(0.0) == pytest.approx(1.0, abs=1e-14)
    rho = s.autocorrelation(np.linspace(0, 50, 301))
    assert np.all(np.abs(rho) <= 1.0 + 1e-9)


def test_blwgn_sinc():
    s = BLWGN(3.0, 0.8)
    tau = np.linspace(0.0, 20.0, 201)
    np.testing.assert_allclose(s.autocorrelation(tau), np.sinc(2 * 0.8 * tau), atol=1e-15)
    assert s.autocorrelation(s.tau_wn) == pytest.approx(0.0, abs=1e-15)


def test_lorentzian_exp_eq10():
    s = Lorentzian(3.0, 0.05)
    tau = np.linspace(-30.0, 30.0, 121)
    np.testing.assert_allclose(s.autocorrelation(tau), np.exp(-2 * np.pi * 0.05 * np.abs(tau)))


def test_tabulated_reproduces_lorentzian():
    lo = Lorentzian(4.0, 0.5)
    f = np.concatenate([[0.0], np.logspace(-4, 5, 9 * 100 + 1) * 0.5])
    tab = TabulatedSpectrum(f, lo.psd(f) / 2.0, sided="two")
    c0 = lo.variance()
    assert tab.variance() == pytest.approx(c0, rel=1e-4)
    tau = np.concatenate([np.linspace(0.0, 100.0 / tab.f_max, 20), np.linspace(0.0, 5.0, 40)])
    assert np.max(np.abs(tab.autocovariance(tau) - lo.autocovariance(tau))) < 1e-4 * c0


def test_tabulated_reproduces_blwgn():
    bl = BLWGN(6.0, 0.8, sided="one")
    f = np.linspace(0.0, 0.8, 17)
    tab = TabulatedSpectrum(f, np.full(f.size, 36.0))
    tau = np.linspace(0.0, 100.0 / 0.8, 400)
    np.testing.assert_allclose(tab.autocovariance(tau), bl.autocovariance(tau), atol=1e-10 * bl.variance())


def test_powerlaw_shape():
    s = PowerLaw(3.0, 2.0, 0.1, 5.0, sided="one", f_ref=1.0)
    assert s.psd(1.0) == pytest.approx(9.0)
    assert s.psd(0.5) == pytest.approx(36.0)
    assert s.psd(0.01) == pytest.approx(s.psd(0.1)) == pytest.approx(900.0)  # plateau
    assert s.psd(5.0) == pytest.approx(9.0 / 25.0)
    assert s.psd(5.0001) == 0.0
    assert s.f_max == 5.0
    assert PowerLaw(3.0, 2.0, 0.1, 5.0).f_ref == 0.1


def test_tabulated_interpolation():
    tab = TabulatedSpectrum([0.0, 1.0, 4.0, 5.0, 6.0], [2.0, 1.0, 16.0, 0.0, 1.0])
    assert tab.psd(0.5) == pytest.approx(1.5)  # segment from f = 0: linear
    assert tab.psd(2.0) == pytest.approx(4.0)  # log–log: 1 → 16 over 1 → 4 Hz is S ∝ f²
    assert tab.psd(4.5) == pytest.approx(8.0)  # segment with a zero end: linear
    assert tab.psd(6.0) == pytest.approx(1.0)
    assert tab.psd(6.01) == 0.0
    assert TabulatedSpectrum([1.0, 2.0], [1.0, 1.0]).psd(0.5) == 0.0  # zero below f[0]


# ----------------------------------------------------------------------------- sums
def test_sum_is_sum_of_parts():
    a, b, c = BLWGN(3.0, 0.5), Lorentzian(2.0, 0.1), PowerLaw(1.0, 1.0, 0.2, 2.0)
    s = a + b + c
    assert isinstance(s, SumSpectrum) and len(s.parts) == 3  # flattened
    assert sum([a, b, c]) == s
    f = np.array([0.0, 0.3, 1.0, 3.0])
    tau = np.array([0.0, 0.4, 2.0])
    np.testing.assert_allclose(s.psd(f), a.psd(f) + b.psd(f) + c.psd(f))
    np.testing.assert_allclose(s.autocovariance(tau),
                               a.autocovariance(tau) + b.autocovariance(tau) + c.autocovariance(tau))
    assert s.variance(0.7) == pytest.approx(a.variance(0.7) + b.variance(0.7) + c.variance(0.7))
    assert s.f_max == math.inf
    assert (a + c).f_max == 2.0
    assert (a + c).bandwidth(1.0) == 2.0
    with pytest.raises(ValueError, match="at least one"):
        SumSpectrum([])
    with pytest.raises(ValueError, match=r"parts\[1\]"):
        SumSpectrum([a, 3.0])


# ----------------------------------------------------------------------------- helpers
def test_correlation_width():
    b = BLWGN(1.0, 0.8)
    # ρ = sinc(2 f_cut τ) (np.sinc: sin(πx)/(πx)) first reaches 1/e at the root x of sinc = 1/e
    from scipy.optimize import brentq

    x = brentq(lambda x: np.sinc(x) - math.exp(-1.0), 0.1, 0.99, xtol=1e-15)
    assert b.correlation_width() == pytest.approx(x / (2 * 0.8), rel=1e-6)
    assert b.correlation_width(0.0) == pytest.approx(b.tau_wn, rel=1e-9)
    assert b.tau_wn == pytest.approx(1.0 / 1.6)
    lo = Lorentzian(1.0, 0.05)
    assert lo.correlation_width() == pytest.approx(1.0 / (2 * math.pi * 0.05))
    assert Spectrum.correlation_width(lo, 0.6) == pytest.approx(lo.correlation_width(0.6), rel=1e-6)
    assert lo.correlation_width(0.0) == math.inf
    p = PowerLaw(1.0, 2.0, 0.05, 2.0)
    w = p.correlation_width(0.5)
    assert p.autocorrelation(w) == pytest.approx(0.5, abs=1e-9)
    assert np.all(p.autocorrelation(np.linspace(0, w, 50)[:-1]) > 0.5)


@pytest.mark.parametrize("name", list(examples()))
def test_scaled_to_rms(name):
    s = examples()[name]
    t = s.scaled_to_rms(42.0)
    assert type(t) is type(s)
    assert t.rms() == pytest.approx(42.0, rel=1e-9)
    np.testing.assert_allclose(t.autocorrelation([0.2, 1.1]), s.autocorrelation([0.2, 1.1]), atol=1e-12)


@pytest.mark.parametrize("name", list(examples()))
def test_dict_json_round_trip(name):
    s = examples()[name]
    d = json.loads(json.dumps(s.to_dict()))
    assert d["shape"] == name
    back = Spectrum.from_dict(d)
    assert back == s and hash(back) == hash(s)
    np.testing.assert_allclose(back.psd([0.01, 0.3, 2.0]), s.psd([0.01, 0.3, 2.0]))
    assert Spectrum.from_dict(json.loads(s.to_json())) == s


def test_from_dict_errors():
    with pytest.raises(ValueError, match="unknown"):
        Spectrum.from_dict({"shape": "pink"})
    with pytest.raises(ValueError, match="shape"):
        Spectrum.from_dict({"lsd": 1.0})
    with pytest.raises(ValueError, match="blwgn"):
        Spectrum.from_dict({"shape": "blwgn", "lsd": 1.0, "f_cut": 1.0, "colour": "red"})


def test_zero_spectrum():
    z = BLWGN(0.0, 1.0)
    assert z.variance() == 0.0
    with pytest.raises(ValueError, match="zero variance"):
        z.autocorrelation(1.0)
    with pytest.raises(ValueError, match="zero variance"):
        z.scaled_to_rms(1.0)


# ----------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "make, words",
    [
        (lambda: BLWGN(1.0, -1.0), ["f_cut = -1 Hz is out of range", "> 0 Hz"]),
        (lambda: BLWGN(-2.0, 1.0), ["lsd = -2", "µrad/√Hz", ">= 0"]),
        (lambda: BLWGN(np.nan, 1.0), ["lsd = nan", "finite"]),
        (lambda: BLWGN(1.0, np.inf), ["f_cut = inf Hz", "finite"]),
        (lambda: BLWGN(1.0, 1.0, sided="both"), ["sided = 'both'", "'one' or 'two'"]),
        (lambda: BLWGN("a", 1.0), ["lsd = 'a' is not a number"]),
        (lambda: Lorentzian(1.0, 0.0), ["f_rolloff = 0 Hz", "> 0 Hz"]),
        (lambda: PowerLaw(1.0, 2.0, 1.0, 0.5), ["f_high = 0.5 Hz", "> 1 Hz"]),
        (lambda: PowerLaw(1.0, 2.0, -1.0, 0.5), ["f_low = -1 Hz", "> 0 Hz"]),
        (lambda: PowerLaw(1.0, np.nan, 0.1, 0.5), ["exponent = nan"]),
        (lambda: PowerLaw(1.0, 2.0, 0.1, 0.5, f_ref=0.0), ["f_ref = 0 Hz", "> 0 Hz"]),
        (lambda: TabulatedSpectrum([0.0, 1.0], [1.0, 1.0], sided=2), ["sided = 2"]),
        (lambda: TabulatedSpectrum([[0.0, 1.0]], [[1.0, 1.0]]), ["f must be 1-D"]),
        (lambda: TabulatedSpectrum([0.0, 1.0, 2.0], [1.0, 1.0]), ["same length", "3 and 2"]),
        (lambda: TabulatedSpectrum([1.0], [1.0]), ["at least 2"]),
        (lambda: TabulatedSpectrum([0.0, np.nan], [1.0, 1.0]), ["f[1] = nan", "not finite"]),
        (lambda: TabulatedSpectrum([-1.0, 1.0], [1.0, 1.0]), ["f[0] = -1 Hz", ">= 0 Hz"]),
        (lambda: TabulatedSpectrum([0.0, 1.0, 3.0], [1.0, -2.0, 1.0]), ["psd[1] = -2", "µrad²/Hz"]),
        (lambda: TabulatedSpectrum([0.0, 2.0, 1.0], [1.0, 1.0, 1.0]), ["f[2] = 1 Hz", "f[1] = 2 Hz",
                                                                      "strictly increasing"]),
        (lambda: TabulatedSpectrum([0.0, 1.0], [0.0, 0.0]), ["zero everywhere"]),
        (lambda: BLWGN(1.0, 1.0).variance(-1.0), ["f_max = -1 Hz", ">= 0 Hz"]),
        (lambda: BLWGN(1.0, 1.0).autocovariance(np.nan), ["tau = nan s"]),
        (lambda: BLWGN(1.0, 1.0).scaled_to_rms(-3.0), ["rms = -3 µrad", ">= 0 µrad"]),
        (lambda: BLWGN(1.0, 1.0).rms(dof=3), ["dof = 3"]),
        (lambda: BLWGN(1.0, 1.0).bandwidth(1.5), ["fraction = 1.5"]),
        (lambda: BLWGN(1.0, 1.0).correlation_width(1.0), ["level = 1"]),
    ],
)
def test_bad_input_messages(make, words):
    with pytest.raises(ValueError) as info:
        make()
    for w in words:
        assert w in str(info.value)


# ----------------------------------------------------------------------------- CSV
GOOD_CSV = """# measured jitter PSD, one-sided
f_Hz, psd_urad2_per_Hz

0.0, 40
0.01, 40   # plateau
0.5, 10
2.0, 0.5
"""


def test_load_csv_file_text_and_path(tmp_path):
    p = tmp_path / "psd.csv"
    p.write_text(GOOD_CSV, encoding="utf-8")
    for src in (p, str(p), GOOD_CSV):
        s = load_psd_csv(src)
        np.testing.assert_allclose(s.f, [0.0, 0.01, 0.5, 2.0])
        np.testing.assert_allclose(s.psd_table, [40.0, 40.0, 10.0, 0.5])
        assert s.sided == "one"
    with p.open(encoding="utf-8") as fh:
        assert load_psd_csv(fh, sided="two").psd(0.0) == pytest.approx(80.0)
    (tmp_path / "ws.txt").write_text("1 2\n2\t3\n3 1e-1\n", encoding="utf-8")
    assert load_psd_csv(tmp_path / "ws.txt").psd(3.0) == pytest.approx(0.1)
    (tmp_path / "semi.csv").write_text("f;psd\n1;2\n2;3\n", encoding="utf-8")
    assert load_psd_csv(tmp_path / "semi.csv").f_max == 2.0


@pytest.mark.parametrize(
    "content, words",
    [
        ("", ["no data rows"]),
        ("# only a comment\n\n", ["no data rows"]),
        ("f, psd\n", ["no data rows"]),
        ("f, psd\n1, 2\n", ["only 1 data row", "line 2"]),
        ("f, psd\n1, 2\n2, abc\n", ["line 3", "PSD = 'abc' is not a number"]),
        ("1, 2\nx, 3\n", ["line 2", "f = 'x' is not a number"]),
        ("1, 2\n2, 3, 4\n", ["line 2", "expected 2 columns", "got 3"]),
        ("1, 2\n2\n", ["line 2", "got 1"]),
        ("1, 2\n2, -3\n", ["line 2", "PSD = -3", ">= 0"]),
        ("1, 2\n2, nan\n", ["line 2", "not finite"]),
        ("1, 2\n\n# c\n1, 3\n", ["line 4", "strictly increasing", "line 1"]),
        ("1, 0\n2, 0\n", ["zero everywhere"]),
        ("f, psd\n1, 2\nfoo, bar\n", ["line 3", "is not a number"]),
    ],
)
def test_load_csv_bad(tmp_path, content, words):
    p = tmp_path / "bad.csv"
    p.write_text(content, encoding="utf-8")
    with pytest.raises(ValueError) as info:
        load_psd_csv(p)
    msg = str(info.value)
    assert "bad.csv" in msg
    for w in words:
        assert w in msg


def test_load_csv_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_psd_csv(str(tmp_path / "nope.csv"))
    with pytest.raises(FileNotFoundError):
        load_psd_csv(tmp_path / "nope.csv")
    with pytest.raises(ValueError, match="sided"):
        load_psd_csv(GOOD_CSV, sided="three")


# ----------------------------------------------------------------------------- properties
spectra = st.one_of(
    st.builds(BLWGN, st.floats(0.1, 500.0), st.floats(1e-3, 10.0)),
    st.builds(Lorentzian, st.floats(0.1, 500.0), st.floats(1e-3, 10.0)),
    st.builds(lambda lsd, n, lo, r: PowerLaw(lsd, n, lo, lo * r),
              st.floats(0.1, 500.0), st.floats(-2.0, 4.0), st.floats(1e-3, 1.0), st.floats(1.5, 50.0)),
)


@settings(max_examples=60, deadline=None)
@given(spectra, st.lists(st.floats(0.0, 100.0), min_size=2, max_size=8))
def test_variance_monotone_in_f_max(s, fs):
    fs = np.sort(np.array(fs))
    v = s.variance(fs)
    assert np.all(np.diff(v) >= -1e-12 * s.variance())
    assert np.all(v <= s.variance() * (1 + 1e-12))


@settings(max_examples=40, deadline=None)
@given(spectra, st.floats(1e-3, 1e3))
def test_scaling_and_correlation_bounds(s, rms):
    t = s.scaled_to_rms(rms)
    assert t.rms() == pytest.approx(rms, rel=1e-9)
    tau = np.array([0.0, 0.1, 1.0, 10.0]) / s.bandwidth(0.5)
    rho = t.autocorrelation(tau)
    assert rho[0] == pytest.approx(1.0)
    assert np.all(np.abs(rho) <= 1.0 + 1e-6)


# ----------------------------------------------------------------- overflowing tables (issue 12 d)
def test_table_whose_one_sided_psd_overflows_is_refused():
    # 1e308 two-sided is 2e308 one-sided: inf, which used to give RMS 0 and "meets the target"
    with pytest.raises(ValueError, match=r"psd\[0\] = 1e\+308 .*overflows"):
        TabulatedSpectrum([0.01, 1.0], [1e308, 1e308], sided="two")
    # one-sided the same value is finite, and so is its power
    assert math.isfinite(TabulatedSpectrum([0.01, 1.0], [1e308, 1e308], sided="one").rms())


def test_table_whose_total_power_overflows_is_refused():
    with pytest.raises(ValueError, match="total power .* overflows"):
        TabulatedSpectrum([0.01, 1e9], [1e306, 1e306], sided="one")


@pytest.mark.parametrize("f", [[1e-300, 2e-300], [0.0, 1e-12], [1.0, 2e9]])
def test_table_frequencies_outside_the_declared_bounds_are_refused(f):
    # near 1e-300 Hz the bandwidth search failed ("Failed to converge after 100 iterations")
    with pytest.raises(ValueError, match=r"table frequencies must be 0 or in \[1e-09, 1e\+09\] Hz"):
        TabulatedSpectrum(f, [1.0, 1.0])
    assert TabulatedSpectrum([0.0, 1e-9, 1e9], [1.0, 1.0, 1.0]).rms() > 0
