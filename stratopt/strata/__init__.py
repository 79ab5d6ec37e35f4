r"""Stratified systems (section 3 of [HLP]_) and the models of sections 4 and 5.

* :class:`DriftlessSystem` — eq. (A1).
* :class:`Field`, :class:`Stratum`, :class:`StratifiedSystem` — strata from contact
  constraints; moving on / off (Defs. 8, 9), Corollary 1, eq. (17).
* :func:`palm_system` (:math:`\Sigma_f`), :func:`fitted_system` (:math:`\Sigma_{fitted}`).
* :mod:`stratopt.strata.analysis` — Proposition 1's brackets, Theorem 1, ranks, the
  report behind ``stratopt verify``.
"""

from stratopt.strata.driftless import DriftlessSystem
from stratopt.strata.models import fitted_system, palm_system
from stratopt.strata.stratified import (
    BottomStratifiedSystem,
    BracketPair,
    Classification,
    Field,
    FieldClassification,
    LieDerivativeTest,
    StratifiedSystem,
    Stratum,
)

__all__ = [
    "DriftlessSystem",
    "Field",
    "Stratum",
    "StratifiedSystem",
    "Classification",
    "FieldClassification",
    "LieDerivativeTest",
    "BracketPair",
    "BottomStratifiedSystem",
    "palm_system",
    "fitted_system",
]
