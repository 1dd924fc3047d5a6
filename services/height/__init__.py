"""Height adaptation (paper section 3.1.3, eqs. 11-14): terrain height at the planned footholds
from a ring of six depth snapshots.

Pure core (numpy, no I/O): `frames` (eqs. 11-13 and the pinhole model), `depth` (the camera's
optional filters, depth sampling), `ring` (snapshot ring, pose history), `search` (the
vectorised height search), `reference` (the same search as a plain loop, for tests and the
benchmark) and `synthetic` (analytic depth rendering for tests and the benchmark).
`node` wires the core to the bus; `bench` times the query.
"""
