"""Inverse design: the design file (:mod:`.spec`), its fields and bases (:mod:`.fields`), its
objective (:mod:`.objective`), the loop of static equilibria (:mod:`.loop`), that of a kinetic
run (:mod:`.kinetic`), what they share (:mod:`.evaluations`) and the driver that hands one to
SciPy (:mod:`.driver`). A layer above :mod:`..run` and
:mod:`..shell`; nothing below imports it."""
