"""Pictures of a run folder without ParaView: one step, a movie, the load path; and of a design folder.

* :mod:`.folder` puts what a picture needs (``--field`` names, per-triangle values)
  over the package's reader of a run folder (:mod:`photoshell_cli.output.reader`);
* :mod:`.surface` draws the deformed surface of one step (isometric view and
  top view, colour bar, light arrow) into a figure it can update frame by frame;
* :mod:`.movie` and :mod:`.path` write an animation and the load-path plot;
* :mod:`.design` draws a design folder (read by :mod:`photoshell_cli.output.design_reader`):
  its designed fields, an iteration's shape against the target, the objective;
* :mod:`.files` writes every picture atomically (through :mod:`photoshell_cli.output.files`).

Only these modules import matplotlib, and only when a picture is made.
"""
