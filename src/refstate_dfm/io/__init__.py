"""Output: VTU files (:mod:`.vtk`), JSON summaries (:mod:`.summary`) and figures (:mod:`.plotting`).

The submodules are imported on demand so that ``import refstate_dfm`` stays light.
"""
__all__ = ["vtk", "summary", "plotting"]
