"""Tooling, not runtime: the benchmarks (with their device and host-read parts), the estimator
tables and the long-run table. Each is a command: ``python -m failsafe_nav.bench`` (also
``failsafe-nav-bench``), ``python -m failsafe_nav.estimators``, ``python -m failsafe_nav.tools.long_runs``.
These may drive the NumPy references and scripted scenes of ``failsafe_nav.testing`` on purpose."""
