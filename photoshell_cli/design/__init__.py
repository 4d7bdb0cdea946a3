"""Inverse design of static equilibria: the design file (:mod:`.spec`), its fields and
bases (:mod:`.fields`), its objective (:mod:`.objective`) and the optimisation loop
(:mod:`.loop`). A layer above :mod:`..run` and :mod:`..shell`; nothing below imports it."""
