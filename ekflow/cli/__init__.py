"""The ``ekflow`` command line.

Every error in what the user asked for is one line on stderr naming the field and the
allowed values, with exit code 2, and nothing is written. A file that cannot be written (a
full disk, a read-only folder) or a cluster that cannot be started is one line too, exit 1;
Ctrl-C is one line, exit 130.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

from solver.kernels import KERNELS
from solver.operators import OPERATOR_FAMILIES

EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130


class UsageError(ValueError):
    """Bad input from the user: reported in one line, exit code 2."""


def _comma_list(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


def _parse_nx(text: str) -> tuple[int, ...]:
    values = []
    for item in _comma_list(text):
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
    for item in _comma_list(text):
        try:
            value = float(item)
        except ValueError:
            raise UsageError(f"--noise: {item!r} is not a number; noise must be finite numbers >= 0") from None
        if not math.isfinite(value) or value < 0:
            raise UsageError(f"--noise: {item} is not allowed; noise must be finite numbers >= 0")
        values.append(value)
    return tuple(values)


def _parse_names(text: str, allowed: list[str], option: str) -> tuple[str, ...]:
    names = _comma_list(text)
    for name in names:
        if name not in allowed:
            raise UsageError(f"{option}: unknown name {name!r}; allowed: {', '.join(allowed)}")
    if not names:
        raise UsageError(f"{option}: give at least one of: {', '.join(allowed)}")
    return tuple(names)


STUDY_DISTRIBUTIONS = ["cartesian", "perturbed", "quasi_ordered"]


def study_operators(arguments: argparse.Namespace) -> int:
    """``ekflow study operators``: the operator convergence study."""
    from ekflow.provenance import provenance
    from ekflow.storage import write_netcdf_atomically
    from ekflow.studies.operators import FULL_NX, QUICK_NX, DistributionCase, run_operator_study
    from ekflow.studies.plots import plot_operator_study

    nx_values = _parse_nx(arguments.nx) if arguments.nx else (QUICK_NX if arguments.quick else FULL_NX)
    families = _parse_names(arguments.families, OPERATOR_FAMILIES.names(), "--families")
    distributions = _parse_names(arguments.distributions, STUDY_DISTRIBUTIONS, "--distributions")
    noise_levels = _parse_noise(arguments.noise)
    if arguments.kernel not in KERNELS:
        raise UsageError(f"--kernel: unknown name {arguments.kernel!r}; allowed: {', '.join(KERNELS.names())}")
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


def _parse_settings(items: Sequence[str] | None) -> dict[str, str]:
    """``--set key=value`` options as a mapping; the scene validates the values."""
    settings: dict[str, str] = {}
    for item in items or ():
        key, equals, value = item.partition("=")
        key = key.strip()
        if not equals or not key:
            raise UsageError(f"--set: {item!r} is not key=value; give one parameter per --set, e.g. --set nx=50")
        if key in settings:
            raise UsageError(f"--set: parameter {key!r} is given twice; give each parameter once")
        settings[key] = value
    return settings


def _scene_output(text: str) -> Path:
    """``--out``, checked writable before the run: a probe file is made and removed there."""
    out = Path(os.path.expanduser(text))
    if out.suffix != ".nc" or out.is_dir():
        raise UsageError(f"--out: {text!r} is not allowed; it must be a file name ending in .nc")
    folder = out.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent  # the folders still to make are made by the write itself
    try:
        if not folder.is_dir():
            raise NotADirectoryError(20, "not a folder", str(folder))
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as error:
        raise UsageError(f"--out: cannot write in {folder}: {error.strerror or error}; allowed: a writable place") from None
    return out


def _compact(value: object) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def list_scenes(arguments: argparse.Namespace) -> int:
    """``ekflow scenes``: every registered scene, its reference and its parameters."""
    from ekflow.scenes import scene as framework  # importing the package registers the scenes

    if not framework.SCENES.names():
        print("no scenes registered")
    for index, name in enumerate(framework.SCENES):
        scene = framework.SCENES[name]
        if index:
            print()
        print(f"{name}: {scene.description}")
        print(f"  reference: {scene.reference}")
        for parameter in scene.parameters:
            units = f" [{parameter.units}]" if parameter.units != "1" else ""
            print(f"  {parameter.describe()}{units}; {parameter.description}")
    return 0


def scene_command(arguments: argparse.Namespace) -> int:
    """``ekflow scene NAME --set key=value ... --out FILE.nc``: one run, one netCDF file."""
    from ekflow.scenes import scene as framework  # importing the package registers the scenes
    from ekflow.scenes.progress import ProgressBar
    from ekflow.storage import write_netcdf_atomically

    scene = framework.SCENES[arguments.name]
    overrides = _parse_settings(arguments.set)
    # Refuse bad input before anything runs or is written; run_scene resolves again, cheaply.
    scene.resolve(overrides)
    out = _scene_output(arguments.out)
    command = "ekflow " + " ".join(shlex.quote(item) for item in arguments.argv)
    try:
        with ProgressBar(scene.name) as progress:
            dataset, result = framework.run_scene(scene.name, overrides, progress, command=command)
    except KeyboardInterrupt:
        print(f"ekflow: interrupted; nothing written to {out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    try:
        write_netcdf_atomically(dataset, out)
    except OSError as error:
        print(f"ekflow: error: cannot write {out}: {error.strerror or error}", file=sys.stderr)
        return EXIT_FAILED
    where = f" at step {result.failed_step}" if result.failed_step is not None and result.status != "ok" else ""
    diagnostics = " ".join(f"{key}={_compact(value)}" for key, value in result.diagnostics.items())
    wall_time = float(dataset["wall_time"])
    print(f"{scene.name}: {result.status}{where} in {wall_time:.2f} s{'; ' + diagnostics if diagnostics else ''}; wrote {out}")
    if result.status in framework.RESULT_STATUSES:  # exit 0: a clogged discharge is a result
        if result.status != "ok":
            print(f"ekflow: scene {scene.name} {result.status}: {result.reason}", file=sys.stderr)
        return 0
    print(f"ekflow: scene {scene.name} {result.status}{where}: {result.reason or 'no reason given'}", file=sys.stderr)
    return EXIT_DIVERGED if result.status == "diverged" else EXIT_FAILED


def _campaign_command(arguments: argparse.Namespace) -> str:
    return "ekflow " + " ".join(shlex.quote(item) for item in arguments.argv)


def campaign_run(arguments: argparse.Namespace) -> int:
    """``ekflow run FILE.yaml [--force]``: run a campaign's runs that are not done yet."""
    from ekflow.campaigns import load_campaign, run_campaign
    from ekflow.campaigns.errors import ClusterError

    campaign = load_campaign(arguments.file, output=arguments.output)  # every check before anything is written
    try:
        outcome = run_campaign(campaign, force=arguments.force, command=_campaign_command(arguments))
    except KeyboardInterrupt:
        # finished runs are on disk and the lock died with the cluster: a rerun resumes
        print(f"ekflow: interrupted; 'ekflow run {arguments.file}' resumes", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as error:
        print(f"ekflow: error: {_os_error(error, campaign.output)}; 'ekflow run {arguments.file}' resumes", file=sys.stderr)
        return EXIT_FAILED
    except ClusterError as error:
        print(f"ekflow: error: {error}", file=sys.stderr)
        return EXIT_FAILED
    return outcome.exit_code()


def _os_error(error: OSError, where: object) -> str:
    """``cannot write FILE: No space left on device``, in one line."""
    reason = error.strerror or " ".join(str(error).split()) or type(error).__name__
    return f"cannot write {error.filename or where}: {reason}"


def campaign_validate(arguments: argparse.Namespace) -> int:
    """``ekflow validate FILE.yaml``: check a campaign and print its expanded runs."""
    from ekflow.campaigns import expand_runs, load_campaign
    from ekflow.campaigns.bounds import check_resources
    from ekflow.campaigns.report import print_runs

    campaign = load_campaign(arguments.file)
    runs = expand_runs(campaign)
    check_resources(campaign, runs)
    print_runs(campaign, runs, sys.stdout)
    return 0


def campaign_status(arguments: argparse.Namespace) -> int:
    """``ekflow status OUTPUT``: the runs of a campaign folder, their files checked, and whether one is running."""
    from ekflow.campaigns.collect import folder_status
    from ekflow.campaigns.report import print_status
    from ekflow.campaigns.store import lock_holder

    status = folder_status(arguments.output)
    print_status(status, lock_holder(status.layout), arguments.output, sys.stdout)
    return EXIT_FAILED if status.problems else 0


def campaign_collect(arguments: argparse.Namespace) -> int:
    """``ekflow collect OUTPUT``: rebuild OUTPUT/campaign.nc and manifest.json from the run files."""
    from ekflow.campaigns import collect_folder

    try:
        dataset, path, problems = collect_folder(arguments.output, command=_campaign_command(arguments))
    except OSError as error:
        print(f"ekflow: error: {_os_error(error, arguments.output)}", file=sys.stderr)
        return EXIT_FAILED
    states = ("ok", "clogged", "diverged", "failed", "pending")
    counts = ", ".join(f"{dataset.attrs[f'runs_{state}']} {state}" for state in states if state != "clogged" or dataset.attrs.get("runs_clogged"))
    print(f"wrote {path}: {dataset.attrs['runs']} runs ({counts})")
    if problems:
        first = next(iter(problems.values()))
        print(
            f"ekflow: {len(problems)} run files missing or corrupt (pending in campaign.nc; e.g. {first}); "
            "'ekflow run' computes them again",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return 0


def report_command(arguments: argparse.Namespace) -> int:
    """``ekflow report OUTPUT... [--out DIR] [--readme README.md]``: speed against error, stability."""
    from ekflow.reports import build_report

    if arguments.out is None and len(arguments.outputs) > 1:
        raise UsageError("--out: required with several OUTPUT folders; give the report's folder")
    out = Path(arguments.out) if arguments.out is not None else Path(arguments.outputs[0])
    outcome = build_report(arguments.outputs, out, arguments.readme, command=_campaign_command(arguments))
    written = [str(outcome.report)] + ([str(outcome.readme)] if outcome.readme else [])
    print(f"wrote {', '.join(written)} and {len(outcome.figures)} figures ({out / 'figures'})")
    return 0


class _OneLineErrorParser(argparse.ArgumentParser):
    """argparse's own errors in one line, like every other error of the command."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_USAGE, f"ekflow: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every ``ekflow`` command."""
    from ekflow.studies.operators import STUDY_KERNEL, STUDY_H_PER_DX

    parser = _OneLineErrorParser(prog="ekflow", description="Electrokinetic flow studies with implicit SPH.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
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

    scenes = commands.add_parser("scenes", help="list the scenes, their references and parameters")
    scenes.set_defaults(handler=list_scenes)
    scene = commands.add_parser("scene", help="run one scene and write its dataset")
    scene.add_argument("name", metavar="NAME", help="a scene listed by 'ekflow scenes'")
    scene.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="a parameter of the scene (repeatable); see 'ekflow scenes'"
    )
    scene.add_argument("--out", required=True, metavar="FILE.nc", help="the run's netCDF file (written even when it fails)")
    scene.set_defaults(handler=scene_command)

    run = commands.add_parser("run", help="run a campaign (a YAML sweep of a scene) on dask")
    run.add_argument("file", metavar="FILE.yaml", help="the campaign file")
    run.add_argument("--force", action="store_true", help="run every run again, even those already done")
    run.add_argument(
        "--output", metavar="DIR", help="output folder, anywhere (replaces the file's output, which must lie below its folder or here)"
    )
    run.set_defaults(handler=campaign_run)
    validate = commands.add_parser("validate", help="check a campaign file and print its runs")
    validate.add_argument("file", metavar="FILE.yaml", help="the campaign file")
    validate.set_defaults(handler=campaign_validate)
    status = commands.add_parser("status", help="the runs of a campaign folder")
    status.add_argument("output", metavar="OUTPUT", help="a campaign's output folder")
    status.set_defaults(handler=campaign_status)
    collect = commands.add_parser("collect", help="rebuild OUTPUT/campaign.nc from the run files")
    collect.add_argument("output", metavar="OUTPUT", help="a campaign's output folder")
    collect.set_defaults(handler=campaign_collect)
    report = commands.add_parser("report", help="speed against error and stability report of collected campaigns")
    report.add_argument("outputs", nargs="+", metavar="OUTPUT", help="campaign output folders (each with campaign.nc)")
    report.add_argument("--out", metavar="DIR", help="report folder (report.md, figures/); default: the one OUTPUT")
    report.add_argument("--readme", metavar="FILE.md", help="replace the ekflow-report block of FILE.md (README.md or docs/results.md); figures in the project's docs/figures")
    report.set_defaults(handler=report_command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ekflow`` console script."""
    parser = build_parser()
    try:
        arguments = parser.parse_args(argv)
    except SystemExit as stop:  # --help, or a usage error already reported in one line
        return stop.code if isinstance(stop.code, int) else EXIT_USAGE
    arguments.argv = list(sys.argv[1:] if argv is None else argv)
    try:
        return arguments.handler(arguments)
    except (UsageError, ValueError) as error:
        print(f"ekflow: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as error:
        print(f"ekflow: error: {_os_error(error, 'a file')}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("ekflow: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
