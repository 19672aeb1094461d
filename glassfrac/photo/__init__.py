"""Crack measurement in photographs: crack map, impact centre, radial count, crossing profile,
rings, tempered-glass fragment counts, debug overlays; and synthetic photographs with ground
truth (:mod:`glassfrac.photo.synth`). NumPy, OpenCV and scikit-image; no JAX."""

from ._analyze import Measurement as Measurement
from ._analyze import analyze as analyze
from ._load import load_image as load_image
from ._load import read_image as read_image
from ._load import to_gray as to_gray
from ._overlay import write_overlay as write_overlay
