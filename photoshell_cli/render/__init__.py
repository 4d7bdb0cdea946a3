"""Pictures of a run folder without ParaView: one step, a movie, the load path.

* :mod:`.folder` reads a run folder (``summary.json``, ``shell.h5``) one step
  and one field at a time and matches the series' steps to the summary's;
* :mod:`.surface` draws the deformed surface of one step (isometric view and
  top view, colour bar, light arrow) into a figure it can update frame by frame;
* :mod:`.movie` and :mod:`.path` write an animation and the load-path plot;
* :mod:`.files` writes every picture atomically.

Only these modules import matplotlib, and only when a picture is made.
"""
