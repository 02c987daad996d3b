"""Sub-commands of the ``linkacq`` CLI, one module each (see linkacq.cli)."""
