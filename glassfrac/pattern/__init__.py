"""Crack patterns: the JAX generator, its statistics and renderers."""

from ._pattern import KINDS as KINDS
from ._pattern import Crack as Crack
from ._pattern import CrackPattern as CrackPattern
from ._pattern import rectangle as rectangle
