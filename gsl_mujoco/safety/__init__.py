"""Safety layer (paper Sec. IV-E): barrier functions and the robust CBF QP of Eq. (rcbf_qp)."""
from .barriers import barriers, margins, num_barriers
from .rcbf import RCBF, closed_form_single, qp_rows

__all__ = ["RCBF", "barriers", "closed_form_single", "margins", "num_barriers", "qp_rows"]
