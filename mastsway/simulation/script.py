"""Test scripts: a list of Adams-style steps (thesis section 4.6).

Steps are written as in SimXpert's script::

    SIMULATE/STATIC
    SIMULATE/DYNAMIC, DURATION=7, DTOUT=0.016666667
    DEACTIVATE/MOTION, locks        (ACTIVATE/... turns an element back on)
    DEACTIVATE/GFORCE, pull

Elements: MOTION ``locks`` (all rotation locks of [motions].locks) or one
joint's lock (``j1``.. ``jN``); GFORCE ``pull``; SFORCE a chain name.  The
lift motions ``free_lift`` and ``main`` cannot be deactivated: their joints
have nothing else to hold them.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

from mastsway.errors import MastswayInputError

MAX_OUTPUT_SAMPLES = 1e6     # per dynamic step: bounds the memory of a run up front
_KV = re.compile(r"^\s*(\w+)\s*=\s*(\S+)\s*$")


@dataclass(frozen=True)
class Step:
    """One script step: kind is "static", "dynamic", "activate" or "deactivate"."""

    kind: str
    duration: float = 0.0      # s, dynamic steps
    dtout: float = 0.0         # s, dynamic steps
    category: str = ""         # MOTION, GFORCE, SFORCE
    element: str = ""

    def __str__(self) -> str:
        if self.kind == "static":
            return "SIMULATE/STATIC"
        if self.kind == "dynamic":
            return f"SIMULATE/DYNAMIC, DURATION={self.duration:g}, DTOUT={self.dtout:.9g}"
        return f"{self.kind.upper()}/{self.category}, {self.element}"


def parse_step(text: str, where: str, model) -> Step:
    """Parse one step string; ``where`` names the file and field for errors."""
    def bad(reason: str):
        raise MastswayInputError(f"{where} = {text!r}: {reason}")

    if not isinstance(text, str):
        bad("a step must be a string")
    head, *rest = [p.strip() for p in text.split(",")]
    head = head.upper()
    if head == "SIMULATE/STATIC":
        if rest:
            bad("SIMULATE/STATIC takes no arguments")
        return Step("static")
    if head == "SIMULATE/DYNAMIC":
        args = {}
        for item in rest:
            m = _KV.match(item)
            if not m:
                bad(f"cannot read {item!r}")
            try:
                args[m.group(1).upper()] = float(m.group(2))
            except ValueError:
                bad(f"{m.group(1)} is not a number")
        if set(args) != {"DURATION", "DTOUT"}:
            bad("SIMULATE/DYNAMIC needs DURATION=... and DTOUT=...")
        if not all(math.isfinite(v) for v in args.values()):
            bad("DURATION and DTOUT must be finite numbers")
        if args["DURATION"] <= 0 or args["DTOUT"] <= 0 or args["DTOUT"] > args["DURATION"]:
            bad("need DURATION > 0 and 0 < DTOUT <= DURATION")
        if args["DURATION"] / args["DTOUT"] > MAX_OUTPUT_SAMPLES:
            bad(f"DURATION/DTOUT = {args['DURATION'] / args['DTOUT']:.3g} output samples; at most "
                f"{MAX_OUTPUT_SAMPLES:g} per step (raise DTOUT)")
        return Step("dynamic", args["DURATION"], args["DTOUT"])
    verb, _, category = head.partition("/")
    if verb not in ("ACTIVATE", "DEACTIVATE") or len(rest) != 1:
        bad("expected SIMULATE/STATIC, SIMULATE/DYNAMIC, ACTIVATE/... or DEACTIVATE/..., ELEMENT")
    element = rest[0]
    if element.upper().startswith("ID="):
        bad("name the element (locks, a joint, pull, a chain) instead of an Adams ID")
    known = {"MOTION": ["locks", *model.joint_names], "GFORCE": ["pull"],
             "SFORCE": list(model.data["chains"])}
    if category not in known:
        bad(f"unknown element type {category!r} (MOTION, GFORCE, SFORCE)")
    if category == "MOTION" and element in ("free_lift", "main", "base"):
        bad("the lift motions cannot be deactivated (nothing else holds their joints)")
    if element not in known[category]:
        bad(f"unknown {category} {element!r} (known: {', '.join(known[category])})")
    return Step(verb.lower(), category=category, element=element)


def parse_script(steps, source: str, model) -> list[Step]:
    """Parse a list of step strings (``[script].steps`` of a model or scenario file)."""
    if not isinstance(steps, list) or not steps:
        raise MastswayInputError(f"{source}: script.steps = {steps!r}: expected a non-empty list")
    parsed = [parse_step(s, f"{source}: script.steps[{i}]", model) for i, s in enumerate(steps)]
    if not any(step.kind == "dynamic" for step in parsed):
        raise MastswayInputError(f"{source}: script.steps = {steps!r}: no SIMULATE/DYNAMIC step, "
                                 f"so nothing moves")
    return parsed


def pull_release(steps: list[Step], pull_start: float) -> float | None:
    """Script time (s) of the last ``DEACTIVATE/GFORCE, pull`` that releases a pull which acts,
    or None.

    The pull acts once it is active (it is at the start) and the script's time is past
    ``pull_start`` (s, the start of its STEP5 profile); deactivating it before then, as the
    operation scenarios do to switch it off, releases nothing.
    """
    t, active, release = 0.0, True, None
    for step in steps:
        if step.kind == "dynamic":
            t += step.duration
        elif step.category == "GFORCE":
            if step.kind == "deactivate" and active and t > pull_start:
                release = t
            active = step.kind == "activate"
    return release
