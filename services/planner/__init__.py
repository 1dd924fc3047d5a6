"""Foot trajectory planner (paper sec. 3.1, eqs. 1-10 and the height rules of sec. 3.1.3).

Pure core (numpy only, no I/O): `gait` (eq. 1 timing), `stride` (eqs. 2-4), `swing` (eq. 5),
`footholds` (eqs. 6-10), `heights` (sec. 3.1.3), `estimator` (the world body pose),
`planner` (the state machine tying them together). `node` wires the core to the bus.
"""
