"""Identity deformation transfer (paper sec. 6): lift 2D landmark edits to 3D, deform the identity mesh.

:func:`edit_identity` takes a :class:`~workbench.sketch.SketchEdit` (from
:func:`workbench.sketch.map_strokes`); :func:`transfer_edit`, under it, takes
the landmark edit on frame t0, lifts the edited landmarks to 3D with
that frame's depth (:func:`lift_edit`) and deforms the neutral identity
mesh towards them with one of :data:`METHODS` (:func:`make_solver`:
:class:`DeformationTransfer`, eqs. 9-11, or libigl's :class:`Biharmonic`
and :class:`Arap`, or a :class:`TransferSolver` plugin): an :class:`IdentityEdit`, saved as a versioned ``.npz``
file (:func:`load_identity_edit`). :func:`transfer_expressions` optionally
carries the expression shapes over to the edited identity.
"""

from workbench.protocols import TransferSolver
from workbench.transfer.expression_transfer import transfer_expressions
from workbench.transfer.identity_edit import (
    JAW_RELEASE_MM,
    IdentityEdit,
    check_edit,
    edit_identity,
    load_identity_edit,
    reprojection_residual,
    transfer_edit,
)
from workbench.transfer.lift import LandmarkTargets, landmark_surface_points, lift_edit
from workbench.transfer.solvers import (
    METHODS,
    Arap,
    Biharmonic,
    Constraints,
    DeformationTransfer,
    TransferWeights,
    make_solver,
)

__all__ = [
    "Arap", "Biharmonic", "Constraints", "DeformationTransfer", "IdentityEdit", "JAW_RELEASE_MM",
    "LandmarkTargets", "METHODS", "TransferSolver", "TransferWeights", "check_edit", "edit_identity",
    "landmark_surface_points", "lift_edit", "load_identity_edit", "make_solver", "reprojection_residual",
    "transfer_edit", "transfer_expressions",
]
