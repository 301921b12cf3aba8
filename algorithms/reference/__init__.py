"""Reference implementations under morlbench's protocol: adapters that drive morl-baselines' agents.

Every ``ref-*`` algorithm trains the morl-baselines (PyPI ``morl-baselines`` 1.3.0) agent of the same
name on morlbench's budget-counted environments, so that a morlbench reimplementation and its
reference run under one harness: same env, budget, seeds and evaluation (``docs/fidelity.md``).
They need the optional ``reference`` extra (``pip install -e ".[reference]"``); nothing outside this
subpackage imports morl-baselines, and each module imports it only when an agent is built.
"""
