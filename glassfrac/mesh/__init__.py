"""Mesh cutting: crack patterns laid on glass meshes, cut into fragments, exported.

Flat panes are cut by exact extrusion of the crack cells; any other watertight mesh by
manifold3d booleans. Fragments carry mass, centroid, inertia, initial velocity and crack-face
groups, and export to GLB, OBJ and USD.
"""

from ._export import EXTENSIONS as EXTENSIONS
from ._export import export as export
from ._fracture import fracture as fracture
from ._fracture import prepare_mesh as prepare_mesh
from ._fragments import Fragment as Fragment
from ._fragments import Fragments as Fragments
from ._impact import Impact as Impact
from ._shapes import pane_mesh as pane_mesh
from ._shapes import windshield as windshield
