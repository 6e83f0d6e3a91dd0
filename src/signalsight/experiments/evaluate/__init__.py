"""Evaluations: detection, counting, the approach view, ATSPM measures and detector speed, each
measured against ground truth or a stated reference."""
