"""Identity deformation transfer (paper sec. 6): lift 2D landmark edits to 3D, deform the identity mesh."""
