"""workbench: sketch-based face editing in videos (Zhao et al., Computers & Graphics 2019)."""

__version__ = "0.1.0"
