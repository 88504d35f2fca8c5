"""The controller interface: what the loop calls every control period, and what it may know.

A controller sees only what a real one would: the time, the measured joint positions and the
reference it is asked to track, plus its own state and its own model. It is built from the
scenario's ``controller`` block and the control period alone (``Kind.build(spec, dt)``; a
plug-in as ``ClassName(params, dt)``, optionally told a ``Context``): it never receives the
plant, the true velocity or the true payload. The one exception is an oracle baseline
(``Kind.oracle``), which the loop hands ground truth through ``observe_truth`` and which is
marked as an oracle everywhere it is shown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, NamedTuple, Optional, Protocol

from ..arm import TwoLinkArm
from ..schema import setting

#: a two-joint signal a closed-form baseline does not have (z1, z2 of a PD law), per joint
NAN_PAIR = (math.nan, math.nan)


class ReferenceSample(NamedTuple):
    """The reference at one control step, per joint: q_d (rad), qdot_d (rad/s), qddot_d
    (rad/s^2)."""

    q: tuple[float, ...]
    qdot: tuple[float, ...]
    qddot: tuple[float, ...]


class Controller(Protocol):
    """One control step: measurement in, torque out; ``signals`` for the recording
    (``observer/qdot_hat``, ``observer/theta_hat``, ``control/z1``, ``control/z2``; NaN where a
    controller has no such quantity). ``oracle`` is True only for a baseline that the loop
    hands ground truth through ``observe_truth(qdot, payload_mass)`` before each step."""

    oracle: bool

    def step(self, t: float, y: tuple[float, ...], ref: ReferenceSample
             ) -> tuple[float, ...]: ...

    def signals(self) -> dict[str, tuple[float, ...]]: ...

    def inertia_definite(self) -> bool: ...


@dataclass(frozen=True)
class Context:
    """What a plug-in may be told besides its settings and the control period, none of it
    ground truth: the number of joints ``n``, their names (the plant MJCF's, in order), the
    control period ``dt`` (s) and ``model``, the MJCF file of the controller's model (its
    block's ``model`` if it has one, else the plant's MJCF file as written, before the
    scenario's plant options: the friction, damping and true payload stay unknown)."""

    n: int
    joint_names: tuple[str, ...]
    dt: float
    model: Optional[Path] = None


@dataclass(frozen=True)
class Kind:
    """A controller type as the registry (``robobs.controllers``) knows it: its ``name`` (the
    scenario's ``controller.type``), its settings dataclass, ``build(spec, dt)`` giving one
    run's controller, whether it is an ``oracle`` (given ground truth), ``compare(shared,
    joints)``: its block in ``robobs compare-controllers`` when the scenario does not configure
    it (None: it needs the scenario's own block), ``lockstep(scenarios, dts, trajectories,
    steps)``: a batch controller serving all of ``scenarios`` or None (then each run steps its
    own), ``batchable(spec, joints)``: whether that batch controller takes ``spec``, and
    ``alone(scenarios, dts, trajectories, steps)``: the batch controller that drives a single
    run where it is faster than the run's own, or None."""

    name: str
    settings: type
    build: Callable[[Any, float], Controller]
    oracle: bool = False
    compare: Optional[Callable[[dict, int], dict]] = None
    lockstep: Optional[Callable[..., Any]] = None
    batchable: Callable[[Any, int], bool] = field(default=lambda spec, joints: False)
    alone: Optional[Callable[..., Any]] = None


def known_setting(what: str = "the parameters of eq. (38) the controller knows"):
    """A controller block's ``known``: the closed form of (38) as its model (two links)."""
    return setting(f"{what} (the two-link closed form); none: the controller's model is model",
                   default=None)


def model_setting(what: str = "n joints; its dynamics from MuJoCo"):
    """A controller block's ``model``: the MJCF of the controller's own model."""
    return setting("path, relative to the scenario file: the MJCF the controller believes the "
                   f"arm is ({what}); wins over known; default when known is absent: "
                   "plant.model as written", default=None)


def payload_body_setting(role: str = "is the payload"):
    """A controller block's ``payload_body``: the body of its model whose mass it adapts or
    assumes."""
    return setting(f"the body of model whose mass {role}", default="payload")


def closed_form(spec) -> TwoLinkArm:
    """The controller's model as the closed form of eq. (38), from its block's ``known``."""
    k = spec.known
    return TwoLinkArm(m1=k.m1, l1=k.l1, l2=k.l2, g=k.g)


def nominal(spec):
    """The controller's model of ``spec.model`` (``nominal.NominalModel``), the mass of
    ``spec.payload_body`` its one parameter; compiled here, its own copy."""
    from ..nominal import NominalModel

    return NominalModel(spec.model, (spec.payload_body,), where=f"controller.model {spec.model}")


def gains(defaults_two: dict, defaults_n: dict, joints: int) -> dict:
    """compare-controllers' gains for an arm of ``joints``: the two-link arm's, or one number
    for every joint on any other."""
    return dict(defaults_two if joints == 2 else defaults_n)


def model_block(shared: dict) -> dict:
    """The scenario controller's model for a baseline's block: ``known``, or ``model`` and
    ``payload_body``."""
    return {k: shared[k] for k in ("known", "model", "payload_body") if shared.get(k) is not None}
