"""Constants of the robust control barrier function QP (paper IV-E, Eq. rcbf_qp).

Each default names its source: paper, sim (authors' simulator) or ours (with the reason).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ._validate import check_choice, check_int, check_positive, check_range, check_vector

__all__: list = []
