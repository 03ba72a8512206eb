"""Sub-commands of the ``nrp`` CLI, one module each (see :mod:`nrp_core.cli`)."""
