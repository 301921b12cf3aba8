"""Single-policy learners that population methods build on (MOSAC for MORL/D)."""
