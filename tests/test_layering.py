"""The core package never imports the UI stack; app/ imports linkacq, never the reverse."""

import ast
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
UI = {"panel", "holoviews", "bokeh"}


def _imported_modules(path: pathlib.Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name.split(".")[0], node.lineno
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module.split(".")[0], node.lineno


def test_core_source_has_no_ui_or_app_imports():
    offenders = []
    for path in sorted((ROOT / "linkacq").rglob("*.py")):
        for mod, line in _imported_modules(path):
            if mod in UI or mod == "app":
                offenders.append(f"{path.relative_to(ROOT)}:{line} imports {mod}")
    assert not offenders, "\n".join(offenders)


def test_importing_every_core_module_loads_no_ui_library():
    modules = sorted(
        ".".join(p.relative_to(ROOT).with_suffix("").parts)
        for p in (ROOT / "linkacq").rglob("*.py")
        if p.name != "__main__.py"
    )
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m)\n"
        f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {sorted(UI)!r})\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         check=True)
    assert out.stdout.strip() == "", f"UI modules loaded by linkacq: {out.stdout.strip()}"


# --- app/ derives no physics (issue 13 part 6) -----------------------------------------------
#: The derived quantities linkacq defines once; app/ calls these, never its own copy.
SHARED = {"windows_per_side", "n_windows_in_passage", "scenario_windows_per_side",
          "window_radii", "scenario_window_radii", "paired_window_radii", "window_asymptote",
          "operating_radius", "detection_radius_at_fixed_energy", "critical_energy",
          "critical_frequency", "revolution_time", "passage_time", "effective_pitch",
          "arc_length", "theta_at_arc_length", "beam_position"}
#: Lower-level formulas app/ has no business calling: it takes the scenario-level quantity.
LOW_LEVEL = {"critical_energy", "detection_radius_at_fixed_energy", "window_detection_radius",
             "accumulated_energy"}


def _names(node):
    return {n.attr if isinstance(n, ast.Attribute) else n.id
            for n in ast.walk(node) if isinstance(n, (ast.Attribute, ast.Name))}


def rederivations(source: str) -> list[str]:
    """Places in ``source`` that define or re-derive a quantity :data:`SHARED` names."""
    found = []
    for node in ast.walk(ast.parse(source)):
        line = getattr(node, "lineno", 0)
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name in SHARED:
            found.append(f"line {line}: defines {node.name}()")
        elif isinstance(node, ast.Call):
            names = _names(node.func)
            args = set().union(*(_names(a) for a in node.args)) if node.args else set()
            if names & {"asinh", "arcsinh"}:
                found.append(f"line {line}: spiral arc length (asinh) re-derived")
            elif names & {"round", "floor", "ceil"} and "integration_time" in args:
                found.append(f"line {line}: windows per passage J re-derived")
            elif names & {"exp"} and {"r_max", "sigma_uc"} <= args:
                found.append(f"line {line}: P(R > R_max) re-derived (use p_outside_scan)")
            elif names & LOW_LEVEL:
                found.append(f"line {line}: calls {sorted(names & LOW_LEVEL)[0]} (use the "
                             "scenario-level quantity)")
        elif isinstance(node, ast.BinOp):
            names = _names(node)
            if {"pi", "sigma_uc"} <= names:
                found.append(f"line {line}: T_rev / γ_min re-derived (π with σ_uc)")
            elif {"track_pitch", "drift_per_rev"} <= names and isinstance(node.op, ast.Add):
                found.append(f"line {line}: effective pitch re-derived (use effective_pitch)")
            elif (isinstance(node.op, ast.Div) and isinstance(node.right, ast.BinOp)
                  and isinstance(node.right.left, ast.Constant) and node.right.left.value == 4
                  and isinstance(node.right.op, ast.Mult)):
                found.append(f"line {line}: f_crit = γ/(4 R_d) re-derived")
    return found


def test_app_derives_no_physics():
    offenders = [f"{p.relative_to(ROOT)} {hit}" for p in sorted((ROOT / "app").rglob("*.py"))
                 for hit in rederivations(p.read_text(encoding="utf-8"))]
    assert not offenders, "\n".join(offenders)


@pytest.mark.parametrize("snippet", [
    # what app/curves.py, app/geometry.py and app/fakemc.py held at 426f18c
    "j = max(1, int(round(t_pass / (2.0 * sc.integration_time))))",
    "f_crit = g / (4.0 * rd)",
    "t_rev = math.sqrt(math.pi / 2.0) * sc.sigma_uc * 2.0 * math.pi / g",
    "s_tab = 0.5 * a * (th * np.sqrt(1.0 + th * th) + np.arcsinh(th))",
    "x = window_asymptote(s, radii, sc.track_pitch + sc.drift_per_rev)",
    "def windows_per_side(sc):\n    return 1",
    "r = analytic.detection_radius_at_fixed_energy(rd, w, g, 1.0, 2.0)",
    "p_out = math.exp(-0.5 * (scenario.r_max / scenario.sigma_uc) ** 2)",
])
def test_the_rederivation_check_catches_the_old_copies(snippet):
    assert rederivations(snippet)


def test_app_views_call_the_shared_definitions():
    """The views that show J, R_d(n), f_crit and T_rev import them from linkacq."""
    used = {p.name: _names(ast.parse(p.read_text(encoding="utf-8")))
            for p in (ROOT / "app").glob("*.py")}
    assert {"scenario_windows_per_side", "scenario_window_radii", "operating_radius",
            "critical_frequency", "revolution_time", "window_asymptote",
            "effective_pitch"} <= used["curves.py"]
    assert {"scenario_windows_per_side", "operating_radius", "Spiral",
            "beam_position"} <= used["geometry.py"]


# --- linkacq.analytic split along responsibilities (issue 13 part 7) --------------------------
#: The public names of linkacq/analytic.py before the split (426f18c), plus those added since.
ANALYTIC_NAMES = """EXPLICIT_MAX_TRACKS GL_ORDER GRADING MAX_TRACKS SCALES_UNITS TRACK_TOL
UNDEFINED_NOTES UNIFORM_SPLITS accumulated_energy auto_tracks band_limited_sigma
correlated_track_p_fail critical_energy critical_frequency detection_radius_at_fixed_energy
drift_per_rev_from_velocity effective_pitch f_min far_field_limit gamma_min max_rolloff
mean_acquisition_time n_windows_in_passage nyquist_frequency operating_radius p_fail
p_miss_given_offset paired_window_radii passage_time revolution_time scales scenario_e_crit
scenario_p_fail tolerable_drift tolerable_pitch tolerable_sigma track_correlation
track_miss_probability track_sum undefined_note velocity_from_drift_per_rev verdict
window_detection_radius window_product_p_fail window_radii window_radii_for_passage
windows_per_side scenario_windows_per_side scenario_window_radii window_asymptote
WINDOW_ASYMPTOTE_EXACT_MAX gamma_at_correlation_width""".split()


def test_linkacq_analytic_keeps_every_public_name():
    from linkacq import analytic

    missing = [n for n in ANALYTIC_NAMES if not hasattr(analytic, n)]
    assert not missing, missing
    assert set(ANALYTIC_NAMES) <= set(analytic.__all__)


def test_analytic_modules_stay_small():
    sizes = {p.name: len(p.read_text(encoding="utf-8").splitlines())
             for p in (ROOT / "linkacq" / "analytic").glob("*.py")}
    assert len(sizes) >= 8 and max(sizes.values()) <= 600, sizes


#: Modules still over the size limit, each with the issue that restructures it (none left:
#: linkacq/noise.py became the package linkacq/noise/ in issue 14).
LARGE_MODULES: dict[str, str] = {}
#: "No module over ~600 lines" (issue 13 part 7): the declaration of every parameter
#: (linkacq/scenario.py) is allowed its few lines over.
MODULE_LINES_MAX = 650


def test_no_module_is_over_the_size_limit():
    """Every module of linkacq/ and app/ has at most MODULE_LINES_MAX lines, except the ones
    listed with the issue that splits them."""
    root = pathlib.Path(__file__).resolve().parents[1]
    over = {}
    for path in sorted([*root.glob("linkacq/**/*.py"), *root.glob("app/*.py")]):
        rel = path.relative_to(root).as_posix()
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > MODULE_LINES_MAX and rel not in LARGE_MODULES:
            over[rel] = n
    assert not over, over
    for rel in LARGE_MODULES:  # a listed module that got small leaves the list
        assert len((root / rel).read_text(encoding="utf-8").splitlines()) > MODULE_LINES_MAX, rel


# --- one runtime, no private access across modules (issue 14 "Structure") ---------------------
def _linkacq_module_aliases(tree, path):
    """Names under which ``path`` imports modules of linkacq/ or app/."""
    pkg = path.relative_to(ROOT).with_suffix("").parts[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.asname or a.name.split(".")[0] for a in node.names
                    if a.name.split(".")[0] in ("linkacq", "app")}
        elif isinstance(node, ast.ImportFrom):
            base = list(pkg[:len(pkg) - node.level + 1]) if node.level else []
            mod = [*base, *(node.module.split(".") if node.module else [])]
            if not mod or mod[0] not in ("linkacq", "app"):
                continue
            for a in node.names:
                target = ROOT.joinpath(*mod, a.name)
                if target.with_suffix(".py").exists() or (target / "__init__.py").exists():
                    out.add(a.asname or a.name)
    return out


def private_accesses(source: str, path: pathlib.Path) -> list[str]:
    """``module._name`` reads in ``source`` where ``module`` is a linkacq/app module."""
    tree = ast.parse(source)
    aliases = _linkacq_module_aliases(tree, path)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_") \
                and not node.attr.startswith("__"):
            base = node.value
            while isinstance(base, ast.Attribute):
                base = base.value
            if isinstance(base, ast.Name) and base.id in aliases:
                found.append(f"line {node.lineno}: {ast.unparse(node)}")
    return found


def test_no_module_reads_another_modules_private_names():
    offenders = [f"{p.relative_to(ROOT)} {hit}"
                 for p in sorted([*ROOT.glob("linkacq/**/*.py"), *ROOT.glob("app/*.py")])
                 for hit in private_accesses(p.read_text(encoding="utf-8"), p)]
    assert not offenders, "\n".join(offenders)


@pytest.mark.parametrize("where, snippet", [
    # what these modules held before issue 14
    ("linkacq/rare.py", "from . import montecarlo\nsc = montecarlo._scenario_of(scenario)"),
    ("linkacq/cost/estimates.py", "from .. import montecarlo\nplan = montecarlo._plan(sc)"),
    ("app/stats.py", "from app import compute\nx = compute._POOL.stats()"),
])
def test_the_private_access_check_catches_the_old_reads(where, snippet):
    assert private_accesses(snippet, ROOT / where)


#: Calls that start worker processes, derive random streams or limit BLAS threads: only
#: linkacq/runtime.py makes them (one pool builder, one seed rule, one BLAS limit).
RUNTIME_ONLY = {"ProcessPoolExecutor", "get_context", "set_forkserver_preload", "ensure_running",
                "Pool", "SeedSequence", "default_rng", "threadpool_limits"}


def test_pools_and_seeds_come_from_the_runtime_module_only():
    offenders = []
    for path in sorted([*ROOT.glob("linkacq/**/*.py"), *ROOT.glob("app/*.py")]):
        if path == ROOT / "linkacq" / "runtime.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                if name in RUNTIME_ONLY:
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno} calls {name}()")
    assert not offenders, "\n".join(offenders)


def test_mc_package_modules_are_each_small_and_montecarlo_is_a_thin_re_export():
    from linkacq import mc, montecarlo, runtime

    sizes = {p.name: len(p.read_text(encoding="utf-8").splitlines())
             for p in (ROOT / "linkacq" / "mc").glob("*.py")}
    assert {"plan.py", "passages.py", "hsm.py", "nlpm.py", "lim.py", "engine.py",
            "results.py"} <= set(sizes) and max(sizes.values()) <= MODULE_LINES_MAX, sizes
    assert len((ROOT / "linkacq" / "montecarlo.py").read_text(encoding="utf-8").splitlines()) < 60
    for name in montecarlo.__all__:
        home = mc if hasattr(mc, name) else runtime
        assert getattr(montecarlo, name) is getattr(home, name), name


# --- linkacq/noise.py split along its samplers (issue 14 "Structure") -------------------------
#: The names other modules, tests and benchmarks read from linkacq.noise before the split.
NOISE_NAMES = """timmer_koenig JitterSampler window_mean_covariance sample_window_means
spectrum_components NYQUIST_PAD NYQUIST_TAIL_TOL SLOW_EMBEDDING_FACTOR""".split()


def test_noise_package_keeps_its_public_names_and_modules_are_small():
    from linkacq import noise

    missing = [n for n in NOISE_NAMES if not hasattr(noise, n)]
    assert not missing, missing
    assert set(NOISE_NAMES[:5]) <= set(noise.__all__)
    assert not (ROOT / "linkacq" / "noise.py").exists()
    sizes = {p.name: len(p.read_text(encoding="utf-8").splitlines())
             for p in (ROOT / "linkacq" / "noise").glob("*.py")}
    assert {"sampler.py", "nyquist.py", "ou.py", "window_means.py", "lim.py"} <= set(sizes)
    assert max(sizes.values()) <= MODULE_LINES_MAX, sizes
