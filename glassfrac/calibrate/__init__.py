"""Calibration: fit the model to photo sets (or hand counts) and write calibration files.

Manifest (:func:`read_manifest`) -> extraction (:func:`extract`, photos only) -> observations
-> MAP (:func:`fit_map`, optimistix BFGS) -> posterior (:func:`sample_posterior`, emcee) ->
:class:`Calibration` (JSON file, :func:`load_calibration`) -> report (:func:`write_report`).
:func:`calibrate` runs the whole chain.
"""

from ._extract import ExtractionResult as ExtractionResult
from ._extract import extract as extract
from ._file import SCHEMA_VERSION as SCHEMA_VERSION
from ._file import Calibration as Calibration
from ._file import load_calibration as load_calibration
from ._fit import ChainTooShortWarning as ChainTooShortWarning
from ._fit import MapResult as MapResult
from ._fit import Posterior as Posterior
from ._fit import fit_map as fit_map
from ._fit import sample_posterior as sample_posterior
from ._manifest import Manifest as Manifest
from ._manifest import ManifestRow as ManifestRow
from ._manifest import SkippedRow as SkippedRow
from ._manifest import read_manifest as read_manifest
from ._model import PARAMETER_NAMES as PARAMETER_NAMES
from ._model import PARAMETERS as PARAMETERS
from ._model import Observation as Observation
from ._model import ObservationData as ObservationData
from ._model import build_data as build_data
from ._model import log_posterior as log_posterior
from ._model import log_posterior_batch as log_posterior_batch
from ._pipeline import CalibrationRun as CalibrationRun
from ._pipeline import calibrate as calibrate
from ._pipeline import calibrate_observations as calibrate_observations
from ._pipeline import observation as observation
from ._pipeline import observations_from_rows as observations_from_rows
from ._report import write_report as write_report
from ._synthetic import simulate_counts as simulate_counts
from ._synthetic import simulate_photos as simulate_photos
from ._synthetic import write_manifest as write_manifest
