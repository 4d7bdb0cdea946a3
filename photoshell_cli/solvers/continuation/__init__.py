"""Path following as a small toolkit: one module per concept, each importing only those
below it (options, state, steps, point, arclength, events, snap, follower; hopf on steps).

:class:`~.follower.Follower` follows a problem's equilibria along its load;
the time integrator (:mod:`..kinetic`) shares its step control and points;
:func:`~.hopf.follow_hopf` follows a Hopf point of a non-potential problem in a second
parameter of its family.
"""
