"""The linkacq dashboard (Panel + HoloViews + Bokeh).

Layout of this package (the physics lives in :mod:`linkacq`; nothing here re-derives it):

* :mod:`app.curves` — scenario → plain numpy data of every view (no GUI import);
* :mod:`app.plots` — data → HoloViews elements (pure; reused with the matplotlib backend);
* :mod:`app.state` — share-link (URL query) parsing/serialisation and CSV export (no GUI import);
* :mod:`app.scheduler` — the Monte Carlo scheduler: one shared process pool, a fair per-session
  queue, cancellation (no GUI import);
* :mod:`app.main` — the Panel application (``panel serve app/main.py`` or ``linkacq serve``).
* :mod:`app.launch` — what ``linkacq serve`` runs: ``panel serve`` with the login secrets taken
  from the environment (never on a command line).
"""
