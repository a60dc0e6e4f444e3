"""``load_controller``: every controller behind one name, or a trained model's directory.

::

    c = selfnav.load_controller("path/to/model" | "expert" | "random" | "vfh" | ..., **options)
    d = c.decide(ranges, bearing_deg, goal_bearing_deg=0.0)

Options go to the controller's constructor (``output_bias=0.1`` for a model,
``seed=3`` for ``random``, ``sim=...`` for ``expert``, which plans with the
simulator's privileged view of the world). ``shield=True`` puts any controller
behind the scan-based safety shield (:mod:`selfnav.controllers.shield`).
Modules are imported on first use, so naming one controller never pays for the
others.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from selfnav.controllers.base import Controller


def _expert(**options: Any) -> Controller:
    if options.get("sim") is None:
        raise ValueError(
            "the expert plans with privileged access to the world: pass sim=<Simulator>"
        )
    from selfnav.controllers.expert import ExpertController

    return ExpertController(**options)


def _random(**options: Any) -> Controller:
    from selfnav.controllers.random import RandomController

    return RandomController(**options)


def _greedy(**options: Any) -> Controller:
    from selfnav.controllers.greedy import GreedyController

    return GreedyController(**options)


def _vfh(**options: Any) -> Controller:
    from selfnav.controllers.vfh import VFHController

    return VFHController(**options)


def _potential_field(**options: Any) -> Controller:
    from selfnav.controllers.potential_field import PotentialFieldController

    return PotentialFieldController(**options)


#: Named controllers; a model directory is the other kind of name.
CONTROLLERS: dict[str, Callable[..., Controller]] = {
    "expert": _expert,
    "greedy": _greedy,
    "potential-field": _potential_field,
    "random": _random,
    "vfh": _vfh,
}
#: Names whose constructors need the simulator (``sim=``).
NEEDS_SIM = frozenset({"expert"})
#: Names whose constructors take a ``seed``.
SEEDED = frozenset({"random"})


def controller_names() -> tuple[str, ...]:
    """The built-in controller names."""
    return tuple(sorted(CONTROLLERS))


def load_controller(name_or_path: str | Path, **options: Any) -> Controller:
    """A controller by name, or a CNN controller from a model directory or ``.onnx`` file.

    Raises:
        ValueError: an unknown name (the message lists the valid ones), or options
            the controller does not take. :class:`selfnav.model.ModelError` (a
            ``ValueError``) for a model directory that cannot be used.
    """
    if options.pop("shield", False):
        from selfnav.controllers.shield import ShieldedController

        return ShieldedController(load_controller(name_or_path, **options))
    from selfnav.controllers.rl import is_rl_dir
    from selfnav.model.store import is_model_dir

    key = str(name_or_path)
    factory = CONTROLLERS.get(key.strip().lower()) if isinstance(name_or_path, str) else None
    if factory is not None and is_model_dir(key):
        raise ValueError(
            f"{key!r} is both a built-in controller and a model here; write ./{key} for the "
            "model, or run from another folder for the built-in"
        )
    if factory is None:
        if is_rl_dir(key):
            from selfnav.controllers.rl import RLController

            factory = RLController
            options = {"model": key, **options}
        elif is_model_dir(key) or (key.endswith(".onnx") and Path(key).is_file()):
            from selfnav.controllers.cnn import CNNController

            factory = CNNController
            options = {"model": key, **options}
        else:
            names = ", ".join(controller_names())
            where = " (that path exists but holds no model.json)" if Path(key).exists() else ""
            raise ValueError(
                f"unknown controller {key!r}{where}: expected one of {names}, "
                "a model directory (one with model.json), or an exported .onnx file"
            )
    try:
        return factory(**options)
    except TypeError as exc:
        raise ValueError(f"controller {key!r}: bad options {sorted(options)}: {exc}") from None
