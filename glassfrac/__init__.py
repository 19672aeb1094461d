"""glassfrac: a differentiable JAX model of impact fracture in glass.

Public names are re-exported here; the modules follow the data flow of DESIGN.md.
"""

from ._errors import GlassfracError as GlassfracError
from .calibrate._file import Calibration as Calibration
from .calibrate._file import load_calibration as load_calibration
from .materials import GlassfracWarning as GlassfracWarning
from .materials import Material as Material
from .materials import get_material as get_material
from .materials import list_materials as list_materials
from .materials import load_material as load_material
from .materials import material_names as material_names
from .physics import Prediction as Prediction
from .physics import SpeedEstimate as SpeedEstimate
from .physics import StarCrackLaw as StarCrackLaw
from .physics import count_cdf as count_cdf
from .physics import count_interval as count_interval
from .physics import count_log_pmf as count_log_pmf
from .physics import count_quantile as count_quantile
from .physics import hertz_contact_time as hertz_contact_time
from .physics import infer_speed as infer_speed
from .physics import kinetic_energy as kinetic_energy
from .physics import mean_radial_count as mean_radial_count
from .physics import plate_modulus as plate_modulus
from .physics import predict as predict
from .physics import speed_for_count as speed_for_count
from .physics import v_star as v_star
from .physics import wave_speed as wave_speed
from .params import Impactor as Impactor
from .params import PatternParams as PatternParams
from .params import pattern_params as pattern_params
from .units import parse_quantity as parse_quantity

__version__ = "0.1.0"
