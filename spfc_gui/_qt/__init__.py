"""The Qt side of the app: the window, its 3D views, panels and the worker thread.

Widgets stay thin: the state and the logic live in the Qt-free models of
:mod:`spfc_gui.components`, which these widgets observe and call. VTK and pyvista objects are
touched in the GUI thread only.
"""
