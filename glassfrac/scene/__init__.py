"""The scene workflow (the original tool's end-to-end flow): a YAML scene of static,
kinematic and dynamic objects -> contacts found frame by frame -> fracture at each contact ->
MuJoCo rigid-body simulation of the fragments -> baked animation (USD, GLB), a JSON record and
a preview picture. Inputs are only read; re-running replaces only the output folder."""

from ._bake import OUTPUTS as OUTPUTS
from ._bake import bake as bake
from ._bake import check_outdir as check_outdir
from ._bake import read_glb_json as read_glb_json
from ._bake import report as report
from ._bake import scene_inputs as scene_inputs
from ._contacts import Contact as Contact
from ._contacts import find_contacts as find_contacts
from ._file import Keyframe as Keyframe
from ._file import Scene as Scene
from ._file import SceneObject as SceneObject
from ._file import World as World
from ._file import load_scene as load_scene
from ._file import parse_scene as parse_scene
from ._shatter import BrokenObject as BrokenObject
from ._shatter import Shattered as Shattered
from ._shatter import shatter as shatter
from ._simulate import Track as Track
