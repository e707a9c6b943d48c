"""The built-in physical terms, registered in this order (the order of their tables on the reference page).

Each term lives in the module of its kernels; this module only registers them (:mod:`spherofuse.registry`).
"""

from ..registry import register_term
from .contact import ContactTerm
from .elastic import SolidTerm
from .fluid import FluidTerm
from .hydrogel import HydrogelTerm
from .links import LinksTerm
from .pairwise import CollisionsTerm, LennardJonesTerm
from .pull import PullTerm
from .tissue import TissueTerm

BUILTIN_TERMS = (SolidTerm, FluidTerm, TissueTerm, PullTerm, LennardJonesTerm, CollisionsTerm, ContactTerm,
                 LinksTerm, HydrogelTerm)
for _term in BUILTIN_TERMS:
    register_term(_term, builtin=True)

__all__ = ["BUILTIN_TERMS"]
