"""Planning and supervision (paper Sec. III-B, IV-B): EMGR Gramians and planner, Phase 0 search,
the deterministic meta-supervisor. Numpy, batched over worlds (leading axis W)."""
from .emgr import (EMGRPlanner, ObservabilityGramian, candidate_directions, local_gramian,
                   planning_sensitivity, sensitivity, singular_values)
from .search import LEVY, SWEEP, Phase0Search, levy_cdf, levy_lengths
from .supervisor import Supervisor, sigmoid

__all__ = ["EMGRPlanner", "ObservabilityGramian", "candidate_directions", "local_gramian",
           "planning_sensitivity", "sensitivity", "singular_values", "LEVY", "SWEEP", "Phase0Search",
           "levy_cdf", "levy_lengths", "Supervisor", "sigmoid"]
