"""The library calls behind single commands: one simulation, a filmed run and its serve
configuration, a detector on a source, a SUMO junction read, a run's event log read."""
