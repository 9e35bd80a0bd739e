"""Physics and conventions two or more models share (numpy, scipy only): the per-tick
discretisation, the lift and its equilibria, the safe state's hold law."""
