"""Argument types shared by several commands, with messages that name the problem."""

from __future__ import annotations

import argparse
import dataclasses
import math
import re
from pathlib import Path
from typing import Any


def point(text: str) -> tuple[float, float]:
    """``X,Y`` in metres."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected X,Y in metres (e.g. 10,20), got {text!r}"
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise argparse.ArgumentTypeError(f"coordinates must be finite, got {text!r}")
    return x, y


def _number(text: str, kind: type, wanted: str, ok) -> float:
    """Parse ``text`` as ``kind`` and check it with ``ok``; ``wanted`` names the rule."""
    try:
        value = kind(text)
    except ValueError:
        noun = "a whole number" if kind is int else "a number"
        raise argparse.ArgumentTypeError(f"expected {noun}, got {text!r}") from None
    if not ok(value):
        raise argparse.ArgumentTypeError(f"expected {wanted}, got {text}")
    return value


def names(text: str) -> tuple[str, ...]:
    """A comma-separated list of names (blanks dropped)."""
    return tuple(k.strip() for k in text.split(",") if k.strip())


def finite(text: str) -> float:
    """A finite number."""
    return _number(text, float, "a finite number", math.isfinite)


def positive_float(text: str) -> float:
    """A finite number > 0."""
    return _number(text, float, "a number > 0", lambda v: math.isfinite(v) and v > 0)


def percent(text: str) -> float:
    """A percentage in 0..100."""
    return _number(text, float, "a percentage in 0..100", lambda v: 0 <= v <= 100)


def positive_int(text: str) -> int:
    """An integer > 0."""
    return int(_number(text, int, "a number > 0", lambda v: v > 0))


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    return int(_number(text, int, "a number >= 0", lambda v: v >= 0))


def run_file(path: Path) -> Path:
    """A run given as its directory (holding ``run.npz``) or as the ``.npz`` itself."""
    return path / "run.npz" if path.is_dir() else path


#: One entry of a Google-style ``Attributes:`` section: ``name: text`` or ``a, b: text``.
_ENTRY = re.compile(r"^ {8}(\w+(?:, \w+)*): (.*)$")


def field_docs(config: type) -> dict[str, str]:
    """Each field's description from a dataclass's Google-style ``Attributes:`` section."""
    lines = (config.__doc__ or "").splitlines()
    starts = [i for i, line in enumerate(lines) if line.strip() == "Attributes:"]
    docs: dict[str, str] = {}
    names: list[str] = []
    for line in lines[starts[0] + 1 :] if starts else []:
        if not line.strip():
            break
        entry = _ENTRY.match(line)
        if entry:
            names = entry.group(1).split(", ")
            docs.update(dict.fromkeys(names, entry.group(2)))
        else:
            for name in names:
                docs[name] += " " + line.strip()
    return docs


def config_argument(
    parser: argparse.ArgumentParser,
    config: type,
    name: str,
    *flags: str,
    **kwargs: Any,
) -> None:
    """Add an option for field ``name`` of the dataclass ``config``, which stays the one
    source of its default, its choices (``metadata={"choices": ...}``) and its help."""
    spec = next(f for f in dataclasses.fields(config) if f.name == name)
    default = spec.default
    kwargs.setdefault("default", default)
    if "choices" in spec.metadata:
        kwargs.setdefault("choices", spec.metadata["choices"])
    help_text = kwargs.pop("help", None) or field_docs(config).get(name, "").rstrip(".")
    kwargs["help"] = f"{help_text} (default: {kwargs['default']})"
    parser.add_argument(*(flags or (f"--{name.replace('_', '-')}",)), dest=name, **kwargs)


def config_from(args: argparse.Namespace, config: type, **values: Any) -> Any:
    """Build ``config`` from the parsed options named after its fields, plus ``values``."""
    names = {f.name for f in dataclasses.fields(config)}
    return config(**{k: v for k, v in vars(args).items() if k in names}, **values)


def world_from_args(args: argparse.Namespace) -> Any:
    """The world a command runs in: ``--world`` if given, else the arena of ``--world-seed``."""
    from selfnav.sim.world import World

    return World.load(args.world) if args.world else World.generate(seed=args.world_seed)


def allow_partial_argument(parser: argparse.ArgumentParser) -> None:
    """``--allow-partial``: read a records directory that is incomplete or partly damaged."""
    parser.add_argument(
        "--allow-partial",
        action="store_true",
        help="use the shards that verify even if the directory is incomplete, unlisted or "
        "partly damaged (every skipped shard is reported, and kept in outputs)",
    )


def report_partial(command: str, notes: list[str]) -> None:
    """Say loudly, on stderr, what ``--allow-partial`` let through."""
    import sys

    for note in notes:
        print(f"selfnav {command}: WARNING (--allow-partial): {note}", file=sys.stderr)


def capped_workers(command: str, workers: int) -> int:
    """``--workers`` capped at a sane multiple of the CPU count, with a note on stderr."""
    import sys

    from selfnav.resources import cap_workers

    workers, note = cap_workers(workers)
    if note:
        print(f"selfnav {command}: note: {note}", file=sys.stderr)
    return workers


def output_path(text: str) -> Path:
    """A path to write to: not empty."""
    if not text.strip():
        raise argparse.ArgumentTypeError("expected a path, got an empty string")
    return Path(text)


def check_output_dir(path: Path, flag: str = "--out") -> None:
    """Refuse, before any work, an output directory that cannot be one: an existing file,
    or a path under a file."""
    for part in (path, *path.parents):
        if part.exists():
            if not part.is_dir():
                what = "is a file" if part == path else f"is under the file {part}"
                raise ValueError(f"{flag} {path}: {what}, not a directory")
            return
