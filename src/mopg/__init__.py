"""mopg: multi-objective policy gradient (RA, PFA, PMGA) with exact and sampled oracles."""

__version__ = "0.1.0"
