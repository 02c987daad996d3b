"""linkacq — acquisition of optical inter-satellite links under beam jitter.

Implements Hechenblaikner, "Impact of spectral noise shape and correlations of laser beam jitter
on acquiring optical links in space", Applied Optics (2022). The core package uses numpy, scipy
and param only; the dashboard lives in ``app/`` and imports this package, never the reverse.
"""

__version__ = "0.1.0"
