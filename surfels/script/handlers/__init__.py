"""The handlers of the script commands other packages build: morph, mesh, render, volume
and mesh sampling, the modeling tools. Each module here is application glue: it reads a
``Command``'s arguments and calls the library (``surfels.morph``, ``surfels.mesh``,
``surfels.render``, ``surfels.volume``, ``surfels.sampling``, ``surfels.tools``), which
knows nothing of sessions or scripts (tests/test_architecture.py keeps it so).
``surfels.script.commands`` names them in ``PLUGINS`` and ``REGISTRARS``."""
