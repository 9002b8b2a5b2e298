"""Constants of the vehicle (paper IV-A-3) and the quadrotor with its velocity controller.

Each default names its source: paper, sim (authors' simulator) or ours (with the reason).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ._validate import check_choice, check_int, check_positive, check_range, check_vector

__all__: list = []
