"""``brachium natural-frequencies``: locked-joint natural frequencies of the arm (JSON)."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from brachium.cli.args import real_list
from brachium.errors import ParameterError, check_choice

#: smallest large-swing amplitude that can be measured [deg]
MIN_SWING_DEG = 1e-3


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``natural-frequencies`` on an ``add_subparsers()`` object."""
    nf = sub.add_parser("natural-frequencies", help="locked-joint natural frequencies (JSON)")
    nf.add_argument("--model", default="arm", help="arm (the only one with two joints)")
    nf.add_argument("--preset", default="table2", help="arm preset: table2 or lan2008")
    nf.add_argument("--initial-angles-deg", default=(0.0, 90.0),
                    type=real_list(2, low=-180.0, high=180.0, unit="deg"),
                    help="locked angles and start of the large swing [deg] (default 0,90)")
    nf.set_defaults(func=run)
    return nf


def run(args: argparse.Namespace) -> int:
    """Print the locked-joint natural frequencies of the arm as JSON."""
    from brachium.analysis.natural_frequencies import locked_pendulum, natural_frequencies
    from brachium.models.arm import PRESETS

    if args.model != "arm":
        raise ParameterError(f"--model: natural-frequencies supports arm only, got {args.model!r}")
    segments = PRESETS[check_choice("--preset", args.preset, PRESETS)]
    shoulder, elbow = (math.radians(v) for v in args.initial_angles_deg)
    for locked, angle, start in (("elbow", elbow, shoulder), ("shoulder", shoulder, elbow)):
        p = locked_pendulum(locked, angle, segments)
        if abs(math.degrees(start - p.equilibrium)) < MIN_SWING_DEG:
            raise ParameterError(
                f"--initial-angles-deg {args.initial_angles_deg[0]:g},"
                f"{args.initial_angles_deg[1]:g}: the {p.free_joint} would start at its "
                f"equilibrium ({math.degrees(p.equilibrium) + 0.0:.4g} deg), so there is no large "
                f"swing to measure; start it away from there (e.g. the default 0,90)")
    result = natural_frequencies(segments, initial=(shoulder, elbow))
    print(json.dumps(result, indent=2))
    return 0
