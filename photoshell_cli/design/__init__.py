"""Inverse design: the design file (:mod:`.spec`), its fields and bases (:mod:`.fields`), its
objective (:mod:`.objective`), the optimisation loop of static equilibria (:mod:`.loop`) and
that of a kinetic run's schedule (:mod:`.kinetic`). A layer above :mod:`..run` and
:mod:`..shell`; nothing below imports it."""
