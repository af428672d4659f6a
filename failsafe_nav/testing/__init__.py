"""What checks the library and is never imported by its runtime (the env chain, training,
evaluation): plain NumPy references of the batched filters, matched step by step in the tests, and
scripted scenes (loops past known landmarks) that the tests, ``bench`` and the long-run table drive."""
