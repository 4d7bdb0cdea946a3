"""``photoshell design`` of a kinetic run: the light schedule's keyframe intensities, and a
projector's mask (held, or turning with the lamp), that minimise an objective summed over the
run's steps (docs/guide/design.md, "A kinetic design").

One evaluation at the coefficients ``c`` (:class:`KineticVariables`) is

1. **the forward run**: the base case's kinetic run at those intensities and that mask,
   stepped by the very integrator ``photoshell run`` steps it with
   (:func:`..run.path_follower`: backward Euler with ``max_step = step``, landing on the
   keyframes, each step's stability settled), so that ``designed_case.toml`` runs the same
   steps. It adds the objective's terms at every step and keeps its states (every one that
   fits :data:`KEEP_BYTES`, else uniform checkpoints), and always the state of a step that
   **snapped** (it lost stability and jumped: Newton from the step's start would not find it
   again);
2. **the gradient** by the discrete adjoint of the steps taken
   (:func:`~..solvers.kinetic_adjoint.gradient`): backward from the last step, re-running the
   stretches between checkpoints, one factorisation and one transposed solve a step whatever
   the number of parameters (the step's ``parameter_vjp``: no matrix in the mask's weights).
   It is exact for the grid the forward run took; the grid moves with ``c`` only where a
   step's Newton count changes its size, a set of measure zero.

**Snaps.** A snap is differentiable while it stays at its step: each step's state is a regular
zero of its residual, whichever branch the jump chose. A snap counts where it released energy
(the integrator's descent past what looked like a fold sometimes lands back on the continuation
of the last state, releasing none: no jump of the map). Where the snaps change between the last
accepted iterate and an evaluation (one appears, vanishes or moves), the map jumps: that is
recorded as a static design's bifurcation is (:meth:`.evaluations.Evaluations._crossed`).

The objective's terms (:class:`KineticObjective`): a ``tracking`` term adds ``w dt_k e_k`` at
each step ``k`` whose end lies in its ``window``, ``e_k`` the axis's misalignment with the lamp
(:class:`~..shell.design.AxisAlignment`) or an observable's squared miss of its ``value``; a
``shape`` or ``observable`` term is the static one at the run's last state.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time

import numpy as np

from ..errors import ConvergenceError
from .evaluations import Evaluation, Evaluations, Stop
from .fields import Field, coefficient_bounds, value_constraints
from .objective import target_positions
from .spec import DesignSpec

#: The memory the forward run may hold its states in (bytes): a run whose every state fits
#: keeps them all (the backward pass re-runs nothing); a longer one keeps every
#: ``sqrt(steps)``-th (uniform checkpoints: about ``2 sqrt(steps)`` states held at once, for
#: one more solve of the steps between them).
KEEP_BYTES = 2**30


class Keyframes:
    """The designed keyframe intensities as the optimiser sees them: their coefficients are
    the designed keyframes' intensities in the base case's unit, the model's are ``c / scale``
    (``scale`` the intensity of ``I = 1`` in the case's unit)."""

    def __init__(self, variable, base: np.ndarray, scale: float):
        self.variable = variable
        self.base = np.array(base, float)                   # the model's, every keyframe
        self.index = np.arange(len(base)) if variable.keyframes is None else np.array(variable.keyframes)
        self.scale = float(scale)
        self.size = len(self.index)

    #: its bounds bound the coefficients (:func:`.fields.coefficient_bounds`)
    constrained = False

    def intensities(self, c) -> np.ndarray:
        """Every keyframe's intensity in the model's units at ``c``."""
        out = self.base.copy()
        out[self.index] = np.asarray(c, float) / self.scale
        return out

    def pull(self, g) -> np.ndarray:
        """``dPhi/dc`` of ``dPhi/dI`` (every keyframe's, the model's units)."""
        return np.asarray(g, float)[self.index] / self.scale

    def initial(self) -> np.ndarray:
        v = self.variable
        c = self.base[self.index] * self.scale if v.initial == "base" else np.full(self.size, float(v.initial))
        return np.clip(c, *v.bounds)

    def record(self, schedule) -> dict:
        lo, hi = self.variable.bounds
        return {"kind": self.variable.kind, "keyframes": [int(i) for i in self.index],
                "times": [float(schedule.times[i]) for i in self.index], "coefficients": self.size,
                "bounds": [lo, hi if np.isfinite(hi) else None], "initial": self.variable.initial}


class KineticVariables:
    """A kinetic design's unknowns ``c``: the keyframe intensities (:class:`Keyframes`), then
    the mask's coefficients (a :class:`~.fields.Field` of the light's weight over the faces,
    which a turning mask turns with the lamp: ``light.mask_turns``), each where designed. The
    run's parameters ``p`` are every keyframe's intensity (K) and, when the run has a mask, its
    weight on every face (F): :meth:`pull` takes ``dPhi/dp`` to ``dPhi/dc``."""

    def __init__(self, variables, schedule, scale: float, base_mask, vertices, triangles, area):
        self.keyframes = self.mask = None
        self.n_keyframes, self.n_faces = len(schedule.times), len(triangles)
        self.base_mask = None if base_mask is None else np.asarray(base_mask, float)
        self.fields = []
        for v in variables:
            if v.kind == "intensity":
                self.keyframes = Keyframes(v, schedule.intensity, scale)
                self.fields.append(self.keyframes)
            else:
                self.mask = Field(v, vertices, triangles, slice(0, len(triangles)))
                self.fields.append(self.mask)
        self.offsets = np.concatenate([[0], np.cumsum([f.size for f in self.fields])]).astype(int)
        self.size = int(self.offsets[-1])
        self._area = area

    def _blocks(self, c):
        return {id(f): np.asarray(c, float)[self.offsets[k]:self.offsets[k + 1]] for k, f in enumerate(self.fields)}

    def intensities(self, c) -> np.ndarray | None:
        """Every keyframe's intensity in the model's units (None: the schedule's own)."""
        return None if self.keyframes is None else self.keyframes.intensities(self._blocks(c)[id(self.keyframes)])

    def weights(self, c) -> np.ndarray | None:
        """The mask's weight per face (None: the base case's own mask, or none)."""
        if self.mask is None:
            return self.base_mask
        return self.mask.values(self._blocks(c)[id(self.mask)])

    def pull(self, g, masked: bool) -> np.ndarray:
        """``dPhi/dc`` of the run's ``dPhi/dp`` (``masked``: the run had a mask, so ``p`` holds its
        weights after the intensities)."""
        g = np.asarray(g, float)
        out = []
        for f in self.fields:
            if f is self.keyframes:
                out.append(f.pull(g[:self.n_keyframes]))
            else:
                if not masked:
                    raise ValueError("the run had no mask to differentiate")
                out.append(f.pull(g[self.n_keyframes:]))
        return np.concatenate(out)

    def initial(self) -> np.ndarray:
        base = np.ones(self.n_faces) if self.base_mask is None else self.base_mask
        return np.concatenate([f.initial() if f is self.keyframes else f.start(base, self._area)
                               for f in self.fields])

    def bounds(self) -> list:
        return coefficient_bounds(self.fields)

    def constraints(self) -> list[dict]:
        """SLSQP's ``0 <= B c <= 1`` at every face of a polynomial mask (:func:`.fields.value_constraints`)."""
        return value_constraints(self.fields, self.offsets, self.size)

    def record(self, schedule) -> list[dict]:
        return [f.record(schedule) if f is self.keyframes else f.record() for f in self.fields]


class KineticObjective:
    """A design's terms summed over a kinetic run's steps (module doc), the
    :mod:`~..solvers.kinetic_adjoint` objective protocol (``term(k, u, y, t)``). ``view``: the
    static problem of the run's schedule (its light, clamps and positions at ``t``), which the
    measures read; ``times``: the steps' ends, a list the forward run appends to as it goes
    (step ``k``'s quadrature weight is ``t_k - t_{k-1}``). ``parts`` sums each term over the
    steps."""

    def __init__(self, terms, targets: dict, view, times: list, end: float):
        from ..shell.design import AxisAlignment, MeanMDotN, ShapeDistance
        from .objective import OBSERVABLE_CLASSES

        self.terms, self.view, self.times, self.end = tuple(terms), view, times, float(end)
        self.measures = []
        for i, term in enumerate(self.terms):
            if term.kind == "shape":
                self.measures.append(ShapeDistance(view, targets[i]))
            elif term.kind == "observable":
                self.measures.append(OBSERVABLE_CLASSES[term.name](view))
            else:
                self.measures.append(AxisAlignment(view) if term.name == "axis" else MeanMDotN(view))
        self._parts: dict[int, dict] = {}

    def _inside(self, term, t: float) -> bool:
        t0, t1 = term.window if term.window is not None else (-np.inf, np.inf)
        return t0 < t <= t1

    def term(self, k, u, y, t):
        from ..solvers.kinetic_adjoint import KineticTerm

        value, grad, parts = 0.0, np.zeros(self.view.n), {}
        dt = self.times[k] - self.times[k - 1] if k > 0 else 0.0
        last = abs(t - self.end) <= 1e-12 * max(1.0, abs(self.end))
        for term, measure in zip(self.terms, self.measures):
            if term.kind == "tracking":
                weight = term.weight * dt
                if not (weight > 0.0 and self._inside(term, t)):
                    continue
            elif not last:
                continue
            else:
                weight = term.weight
            out = measure.evaluate(u, t)
            if term.kind == "shape" or (term.kind == "tracking" and term.name == "axis"):
                part, g = weight * out.value, weight * np.asarray(out.state_gradient)
            else:
                miss = out.value - term.value
                part, g = weight * miss * miss, 2.0 * weight * miss * np.asarray(out.state_gradient)
            if term.kind == "observable":
                parts[f"{term.label}_value"] = float(out.value)
            parts[term.label] = parts.get(term.label, 0.0) + float(part)
            value += part
            grad += g
        self._parts[k] = parts
        return KineticTerm(float(value), grad)

    @property
    def parts(self) -> dict:
        """Each term summed over the steps, an observable's value at the end, and a tracked
        axis's rms misalignment over its window in degrees (``tracking:axis_rms_deg``:
        ``asin sqrt(sum dt sin^2 / window)``)."""
        out: dict[str, float] = {}
        for k in sorted(self._parts):
            for name, v in self._parts[k].items():
                out[name] = v if name.endswith("_value") else out.get(name, 0.0) + v
        times = np.asarray(self.times, float)
        dt = np.diff(times, prepend=times[0])
        for term in self.terms:
            if term.kind == "tracking" and term.name == "axis" and term.label in out:
                span = float(sum(d for d, t in zip(dt, times) if self._inside(term, t)))
                mean = out[term.label] / (term.weight * span) if span > 0 else 0.0
                out[f"{term.label}_rms_deg"] = float(np.degrees(np.arcsin(np.sqrt(np.clip(mean, 0.0, 1.0)))))
        return out


class KineticDesignLoop(Evaluations):
    """A kinetic design's model, keyframes, objective and evaluations (module doc), with the
    interface :func:`.driver.run_design` drives (``c0``, ``fields``, ``evaluate``, ``accept``,
    ``best``, ``describe``, ``cell_fields``, ``designed_case``)."""

    #: an evaluation reports no count of negative eigenvalues (its run's snaps are watched instead)
    potential = False

    def __init__(self, spec: DesignSpec, *, log=None, should_stop=None):
        from ..case.units import intensity_scale
        from ..run import case_schedule, clamp_motion, path_follower

        self._start(spec, log, should_stop)
        given, case, model = spec.case, self.case, self.model
        self.schedule = case_schedule(case, model)
        self.motion = clamp_motion(case, model)
        scale = intensity_scale(given.data) if given.data["light"]["intensity_unit"] == "W/m2" else 1.0
        base_mask, self.schedule = self.schedule.weight, self.schedule.masked(None)
        self.fields = KineticVariables(spec.variables, self.schedule, scale, base_mask, model.vertices,
                                       model.triangles, model.area)
        self.c0 = self.fields.initial()
        length = float(given.data.get("units", {}).get("length", 1.0))
        self.targets = {i: target_positions(term, model, spec.source, length)
                        for i, term in enumerate(spec.objective) if term.kind == "shape"}
        self.t_end = self.schedule.end
        _, _, solver, options = path_follower(case, model, self.schedule, self.motion)
        self.solver_name, self.newton = solver.name, options.newton
        self.objective = self   # run_design writes ``objective.targets``

    # -- one evaluation ---------------------------------------------------------------
    def _run(self, c):
        """The forward run at ``c`` (module doc): ``(problem, integrator, tape, objective)``; a
        snap or a failed step is a ConvergenceError."""
        from ..run import path_follower
        from ..shell.problem import ShellProblem
        from ..solvers.kinetic_adjoint import Tape
        from ..solvers.records import Snap

        intensities, weights = self.fields.intensities(c), self.fields.weights(c)
        schedule = self.schedule if intensities is None else dataclasses.replace(self.schedule, intensity=intensities)
        problem, integrator, _, _ = path_follower(self.case, self.model, schedule.masked(weights), self.motion)
        times: list[float] = []
        objective = KineticObjective(self.spec.objective, self.targets,
                                     ShellProblem(self.model, schedule, self.motion), times, self.t_end)
        kept, held, counts = {}, {}, {"newton_iterations": 0, "factorizations": 0, "value": 0.0}
        every = self.checkpoint(problem)

        snaps: list[float] = []
        seen = [0]

        def on_step(rec, u):
            k, t = rec.index, float(rec.time)
            times.append(t)
            h = np.array(integrator.history)
            held["last"] = (np.array(u), h, h[0])
            new = [e for e in integrator.events[seen[0]:] if isinstance(e, Snap)]
            seen[0] = len(integrator.events)
            snapped = bool(new)
            if any(e.energy_released > 0.0 for e in new):
                snaps.append(t)
            # a snapped step's state is kept: Newton from the step's start would not find it again
            if k % every == 0 or snapped:
                kept[k] = held["last"]
            counts["value"] += objective.term(k, held["last"][0], h[0], t).value
            counts["newton_iterations"] += int(rec.newton_iterations)
            counts["factorizations"] += int(rec.factorizations)

        u0 = integrator.initial(np.zeros(problem.n), on_step)
        status = integrator.run(u0, self.schedule.start, 0, on_step)
        if status != "complete":
            raise ConvergenceError(f"the run stopped before its end ({integrator.stopped or status})")
        value = counts.pop("value")
        return problem, integrator, Tape(np.array(times), kept, held["last"], value, counts), objective, snaps

    def checkpoint(self, problem) -> int:
        """Steps between the states kept (:data:`KEEP_BYTES`), from the steps the schedule
        asks for (its length over ``light.step``, one more per keyframe)."""
        steps = (self.t_end - self.schedule.start) / self.case.data["light"]["step"] + len(self.schedule.times)
        state = 8 * (problem.n + 3 * len(self.model.triangles))
        return 1 if steps * state <= KEEP_BYTES else max(1, int(math.ceil(math.sqrt(steps))))

    def _evaluate(self, c) -> Evaluation:
        from ..solvers.kinetic_adjoint import gradient

        t0 = time.perf_counter()
        try:
            problem, integrator, tape, objective, snaps = self._run(c)
        except ConvergenceError as exc:
            if not self.evaluations:
                raise ConvergenceError(f"the base case's kinetic run cannot start the design: {exc}") from None
            raise Stop(f"evaluation {len(self.evaluations)}: {exc}; the design ends at its best iterate") from None
        count0, t1 = integrator.factor.count, time.perf_counter()
        masked = problem.mask is not None
        parameters = self.fields.n_keyframes + (self.fields.n_faces if masked else 0)
        out = gradient(problem, tape, objective, self.newton, integrator.factor, parameters)
        u = tape.last[0]
        positions = self.model.positions(u, problem.boundary(self.t_end))
        cost = {"newton_iterations": tape.counts["newton_iterations"],
                "factorizations": tape.counts["factorizations"] + integrator.factor.count - count0,
                "adjoint_solves": out.solves, "adjoint_factorizations": out.factorizations,
                "steps": tape.steps, "snaps": len(snaps), "rerun_steps": out.rerun_steps,
                "held_states": out.held_states, "adjoint_residual": out.residual,
                "forward_time": t1 - t0, "gradient_time": time.perf_counter() - t1,
                "wall_time": time.perf_counter() - t0}
        return Evaluation(len(self.evaluations), c, out.value, objective.parts, self.fields.pull(out.gradient, masked),
                          u, None, None, positions, cost, snaps=[round(t, 12) for t in snaps],
                          cells={"photo_curvature": np.array(tape.last[1][0])}
                          | ({} if self.fields.mask is None else {"light_weight": self.fields.weights(c)}))

    def _check(self, ev: Evaluation) -> None:
        """A snap that appeared, vanished or moved to another step since the last accepted
        iterate: the run's map jumps between them (module doc), recorded as a static design's
        bifurcation is and acted on by ``optimizer.on_bifurcation``."""
        if not self.accepted or ev.snaps == self.accepted[-1].snaps:
            return
        before = self.accepted[-1].snaps
        self._crossed(ev, {"snaps_before": before, "snaps_after": ev.snaps}, "the run's snaps changed",
                     f"at t = {before or 'none'} -> {ev.snaps or 'none'}")

    # -- what run_design writes -------------------------------------------------------
    def describe(self) -> dict:
        model = self.model
        return {"coupling": "kinetic", "mesh": {"vertices": len(model.vertices), "faces": len(model.triangles)},
                "final_load": self.t_end, "variables": self.fields.record(self.schedule)}

    def cell_fields(self, c) -> dict:
        return dict(self.evaluate(c).cells)

    def designed_case(self, best: Evaluation):
        """The base case (its resolved tables) with the best intensities in its keyframes and
        the best mask as ``designed_mask.npy`` (clipped to [0, 1], as a case's mask must be)."""
        from ..output import layout

        data = copy.deepcopy(self.spec.case.data)
        data["output"]["directory"] = ""
        keyframes = self.fields.keyframes
        if keyframes is not None:
            k = self.fields.fields.index(keyframes)
            c = best.c[self.fields.offsets[k]:self.fields.offsets[k + 1]]
            for i, value in zip(keyframes.index, c):
                data["light"]["keyframes"][int(i)]["intensity"] = float(value)
        mask = None
        if self.fields.mask is not None:
            mask = np.clip(self.fields.weights(best.c), 0.0, 1.0)
            data["light"]["mask"] = layout.DESIGNED_MASK
        return data, None, mask
