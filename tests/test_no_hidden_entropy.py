"""All randomness comes from a seed (docs/reproduction.md): no source draws hidden entropy.

A static check of linkacq/ and app/: numpy's global RNG functions (np.random.rand, .normal, …),
``default_rng()`` without a seed, the ``random`` module, and scipy calls that draw internally
(``.cdf``/``.rvs`` of scipy.stats objects, ``scipy.stats.qmc`` engines) without an explicit
generator are refused.  (scipy's multivariate normal CDF was such a call: unseeded QMC.)
"""

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: numpy.random names that take or make an explicit seed / generator
SEEDED = {"default_rng", "SeedSequence", "Generator", "PCG64", "PCG64DXSM", "Philox", "SFC64",
          "BitGenerator"}
#: keywords that pass an explicit generator or seed
RNG_KEYWORDS = {"rng", "random_state", "seed"}
#: scipy calls that may draw random numbers internally
DRAWING_METHODS = {"cdf", "logcdf", "rvs"}
QMC_ENGINES = {"Sobol", "Halton", "LatinHypercube", "PoissonDisk", "MultivariateNormalQMC",
               "MultinomialQMC"}


def _dotted(node):
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
    return ".".join(reversed(parts))


def _offences(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    imports_stats = any(isinstance(n, ast.ImportFrom) and (n.module or "").startswith("scipy.stats")
                        for n in ast.walk(tree))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import) and any(a.name == "random" for a in node.names):
            yield node.lineno, "imports the global 'random' module"
        if not isinstance(node, ast.Call):
            continue
        name = _dotted(node.func)
        keywords = {k.arg for k in node.keywords}
        last = name.rsplit(".", 1)[-1]
        if ".random." in f".{name}" and last not in SEEDED and name.split(".")[-2:-1] == ["random"]:
            yield node.lineno, f"{name}(): numpy's global generator"
        if last == "default_rng" and not node.args and not keywords:
            yield node.lineno, "default_rng() without a seed"
        if last in QMC_ENGINES and not keywords & RNG_KEYWORDS:
            yield node.lineno, f"{name}() without rng/seed"
        if (imports_stats and last in DRAWING_METHODS and isinstance(node.func, ast.Attribute)
                and not keywords & RNG_KEYWORDS and _may_draw(node)):
            yield node.lineno, f"{name}() without rng (scipy may draw internally)"


def _may_draw(call):
    """.rvs always draws; .cdf/.logcdf only for multivariate distributions (QMC), which in
    linkacq are the objects named ``dist`` or built by multivariate_normal."""
    if call.func.attr == "rvs":
        return True
    owner = call.func.value
    return ("multivariate" in _dotted(owner)
            or (isinstance(owner, ast.Name) and owner.id == "dist"))


def test_no_source_draws_hidden_entropy():
    offenders = [f"{p.relative_to(ROOT)}:{line}: {why}"
                 for d in ("linkacq", "app") for p in sorted((ROOT / d).rglob("*.py"))
                 for line, why in _offences(p)]
    assert not offenders, "\n".join(offenders)


def test_the_check_finds_the_old_unseeded_cdf(tmp_path):
    """The check can fail: the exact LIM's former call, and the global-RNG idioms."""
    bad = tmp_path / "bad.py"
    bad.write_text("import numpy as np\nfrom scipy.stats import multivariate_normal\n"
                   "dist = multivariate_normal(mean=[0, 0], cov=[[1, 0], [0, 1]])\n"
                   "p = dist.cdf([1, 1], lower_limit=[0, 0])\n"
                   "x = np.random.normal(size=3)\n"
                   "g = np.random.default_rng()\n", encoding="utf-8")
    found = [why for _, why in _offences(bad)]
    assert len(found) == 3, found
