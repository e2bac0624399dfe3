"""The workbench window: video frame, 3D fitted mesh and contour lines side by side (PyVista + Qt)."""
