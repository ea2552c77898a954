"""What binds the domains to the algorithms, and runs them.

``protocols`` (the domains' sampling protocols as typed configs), ``algorithm_configs`` (the
algorithms' typed configs), ``defaults`` (which algorithms run where, with which values),
``configs`` (the one route from a command line to a :class:`~mopg.experiments.configs.RunConfig`), ``bindings`` (oracles, evaluation,
one-policy oracles), ``manifolds`` (PMGA's manifolds), ``references`` (reference fronts),
``guards`` (memory and finiteness checks), ``algorithms`` (how each algorithm is called),
``runner`` (a run, measured and written), ``rundirs`` / ``fronts`` (run directories read back),
``tables`` (the paper's tables, cached parallel runs).
"""
