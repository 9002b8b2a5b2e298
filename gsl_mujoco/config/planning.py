"""Constants of EMGR Gramians and planner (III-B), Phase 0 search, the meta-supervisor (IV-B) and the 15-D state (IV-A-1).

Each default names its source: paper, sim (authors' simulator) or ours (with the reason).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ._validate import check_choice, check_int, check_positive, check_range, check_vector

__all__: list = []
