"""``ekflow study operators``: the operator convergence study."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from ekflow.cli.common import UsageError, comma_list
from solver.kernels import KERNELS
from solver.operators import OPERATOR_FAMILIES
from solver.registry import did_you_mean

STUDY_DISTRIBUTIONS = ["cartesian", "perturbed", "quasi_ordered"]


def _parse_nx(text: str) -> tuple[int, ...]:
    values = []
    for item in comma_list(text):
        try:
            value = int(item)
        except ValueError:
            raise UsageError(f"--nx: {item!r} is not an integer; nx must be integers >= 4") from None
        if value < 4:
            raise UsageError(f"--nx: {value} is too small; nx must be integers >= 4")
        values.append(value)
    if len(values) < 2:
        raise UsageError("--nx: give at least two resolutions (integers >= 4) so that a rate can be fitted")
    return tuple(sorted(set(values)))


def _parse_noise(text: str) -> tuple[float, ...]:
    values = []
    for item in comma_list(text):
        try:
            value = float(item)
        except ValueError:
            raise UsageError(f"--noise: {item!r} is not a number; noise must be finite numbers >= 0") from None
        if not math.isfinite(value) or value < 0:
            raise UsageError(f"--noise: {item} is not allowed; noise must be finite numbers >= 0")
        values.append(value)
    return tuple(values)


def parse_names(text: str, allowed: list[str], option: str) -> tuple[str, ...]:
    """Comma-separated names, each one of ``allowed`` (a near miss is suggested)."""
    names = comma_list(text)
    for name in names:
        if name not in allowed:
            raise UsageError(f"{option}: unknown name {name!r}{did_you_mean(name, allowed)}; allowed: {', '.join(allowed)}")
    if not names:
        raise UsageError(f"{option}: give at least one of: {', '.join(allowed)}")
    return tuple(names)


def study_operators(arguments: argparse.Namespace) -> int:
    """``ekflow study operators``: the operator convergence study."""
    from ekflow.provenance import provenance
    from ekflow.storage import write_netcdf_atomically
    from ekflow.studies.operators import FULL_NX, QUICK_NX, DistributionCase, run_operator_study
    from ekflow.studies.plots import plot_operator_study

    nx_values = _parse_nx(arguments.nx) if arguments.nx else (QUICK_NX if arguments.quick else FULL_NX)
    families = parse_names(arguments.families, OPERATOR_FAMILIES.names(), "--families")
    distributions = parse_names(arguments.distributions, STUDY_DISTRIBUTIONS, "--distributions")
    noise_levels = _parse_noise(arguments.noise)
    if arguments.kernel not in KERNELS:
        raise UsageError(
            f"--kernel: unknown name {arguments.kernel!r}{did_you_mean(arguments.kernel, KERNELS.names())}; "
            f"allowed: {', '.join(KERNELS.names())}"
        )
    if not (math.isfinite(arguments.h_per_dx) and arguments.h_per_dx > 0):
        raise UsageError(f"--h-per-dx: {arguments.h_per_dx} is not allowed; it must be a finite number > 0")
    cases = []
    for name in distributions:
        if name == "perturbed":
            cases += [DistributionCase("perturbed", noise) for noise in noise_levels]
        else:
            cases.append(DistributionCase(name))
    start = time.perf_counter()
    dataset = run_operator_study(nx_values, families, cases, arguments.kernel, arguments.h_per_dx, arguments.seed)
    command = "ekflow " + " ".join(sys.argv[1:]) if sys.argv else "ekflow study operators"
    dataset.attrs.update(provenance(dataset.attrs["title"], command))
    out = Path(arguments.out)
    write_netcdf_atomically(dataset, out / "operators.nc")
    plot_operator_study(dataset, out / "operators.png")
    print(f"observed order (slope of log L2 error against log h), nx = {', '.join(map(str, nx_values))}:")
    print(f"{'distribution':<16}" + "".join(f"{f + ' ' + o:>22}" for f in families for o in ("gradient", "laplacian")))
    for distribution in dataset["distribution"].values:
        row = [float(dataset["rate"].sel(family=f, operator=o, distribution=distribution)) for f in families for o in ("gradient", "laplacian")]
        print(f"{distribution:<16}" + "".join(f"{value:>22.2f}" for value in row))
    print(f"wrote {out / 'operators.nc'} and {out / 'operators.png'} in {time.perf_counter() - start:.1f} s")
    return 0


def add_parsers(commands: Any) -> None:
    """The ``study`` command and its studies."""
    from ekflow.studies.operators import STUDY_H_PER_DX, STUDY_KERNEL

    study = commands.add_parser("study", help="numerical studies of the discretisation")
    studies = study.add_subparsers(dest="study", required=True, metavar="STUDY")
    operators = studies.add_parser("operators", help="gradient and Laplacian error against resolution")
    operators.add_argument("--out", required=True, help="output folder (operators.nc, operators.png)")
    operators.add_argument("--quick", action="store_true", help="nx up to 100 only (under a minute)")
    operators.add_argument("--nx", help="comma-separated resolutions, particles per side (default 25,50,100,200)")
    operators.add_argument("--families", default=",".join(OPERATOR_FAMILIES.names()), help="operator families")
    operators.add_argument("--distributions", default=",".join(STUDY_DISTRIBUTIONS), help="particle distributions")
    operators.add_argument("--noise", default="0.05,0.1,0.2,0.3", help="noise amplitudes (units of dx) of the perturbed curves")
    operators.add_argument("--kernel", default=STUDY_KERNEL, help=f"kernel: {', '.join(KERNELS.names())}")
    operators.add_argument("--h-per-dx", type=float, default=STUDY_H_PER_DX, help="smoothing length in units of dx")
    operators.add_argument("--seed", type=int, default=0, help="seed of the random distributions")
    operators.set_defaults(handler=study_operators)
