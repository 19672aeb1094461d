"""Crack patterns: the JAX generator, its statistics and renderers."""

from ._pattern import KINDS as KINDS
from ._pattern import Crack as Crack
from ._pattern import CrackPattern as CrackPattern
from ._pattern import rectangle as rectangle
from ._generate import Capacity as Capacity
from ._generate import RawPattern as RawPattern
from ._generate import check_outline as check_outline
from ._generate import generate as generate
from ._generate import generate_raw as generate_raw
