"""``ekflow run | validate | status | collect | report``: campaigns."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, Sequence

from ekflow.cli.common import EXIT_FAILED, EXIT_INTERRUPTED, UsageError, command_line, comma_list, os_error

#: The statuses ``--failed`` runs again: ended, but not as a result.
RERUN_STATUSES = ("failed", "diverged")


def _load(arguments: argparse.Namespace, output: str | None = None) -> Any:
    from ekflow.campaigns import load_campaign

    return load_campaign(arguments.file, output=output, overrides=arguments.overrides)


def _selected_keys(campaign: Any, runs: Sequence[Any], only: Sequence[str]) -> set[str]:
    """Keys of the runs whose parameters have every ``--only KEY=VALUE``."""
    from ekflow.campaigns.overrides import matches, parse_selection, typed_selection
    from ekflow.scenes import SCENES

    selection = typed_selection(SCENES[campaign.scene], parse_selection(only))
    keys = {run.key for run in runs if matches(run.parameters, selection)}
    if not keys:
        swept = "; ".join(f"{name}: {', '.join(map(str, values))}" for name, values in {**campaign.grid, **campaign.zip}.items())
        wanted = " ".join(only)
        raise UsageError(f"--only: no run of the campaign has {wanted}; the swept values are {swept or 'none'}")
    return keys


def _failed_keys(campaign: Any, runs: Sequence[Any]) -> set[str]:
    """Keys of the runs whose recorded status in the output folder is failed or diverged."""
    from ekflow.campaigns.collect import folder_status

    if not (Path(campaign.output) / "campaign.yaml").is_file():
        return set()
    entries = folder_status(campaign.output).entries
    return {run.key for run in runs if entries.get(run.key, {}).get("status") in RERUN_STATUSES}


def campaign_run(arguments: argparse.Namespace) -> int:
    """``ekflow run FILE.yaml [KEY=VALUE ...] [--force] [--only KEY=VALUE] [--failed]``."""
    from ekflow.campaigns import run_campaign
    from ekflow.campaigns.errors import ClusterError
    from ekflow.campaigns.expand import expand_runs

    campaign = _load(arguments, arguments.output)  # every check before anything is written
    if campaign.cluster.kind != "local":  # started by ekflow.cli.main for a local cluster's workers
        from ekflow.campaigns.forkserver import stop_forkserver

        stop_forkserver()
    only = None
    force = arguments.force
    if arguments.only or arguments.failed:
        runs = expand_runs(campaign)
        only = _selected_keys(campaign, runs, arguments.only) if arguments.only else {run.key for run in runs}
        if arguments.failed:
            only &= _failed_keys(campaign, runs)
            force = True  # a failed run has its file: it is run again only when asked
            if not only:
                print(f"campaign {campaign.name}: no failed or diverged runs to run again in {campaign.output}")
                return 0
    try:
        outcome = run_campaign(campaign, force=force, command=command_line(arguments), only=only)
    except KeyboardInterrupt:
        # finished runs are on disk and the lock died with the cluster: a rerun resumes
        print(f"ekflow: interrupted; 'ekflow run {arguments.file}' resumes", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as error:
        print(f"ekflow: error: {os_error(error, campaign.output)}; 'ekflow run {arguments.file}' resumes", file=sys.stderr)
        return EXIT_FAILED
    except ClusterError as error:
        print(f"ekflow: error: {error}", file=sys.stderr)
        return EXIT_FAILED
    if only is not None:  # the exit code of what was asked for
        from ekflow.campaigns.execute import CampaignOutcome

        chosen = [run for run in outcome.runs if run.key in only]
        return CampaignOutcome(chosen, outcome.entries).exit_code()
    return outcome.exit_code()


def campaign_validate(arguments: argparse.Namespace) -> int:
    """``ekflow validate FILE.yaml [KEY=VALUE ...]``: check a campaign and print its expanded runs."""
    from ekflow.campaigns import expand_runs
    from ekflow.campaigns.bounds import check_resources
    from ekflow.campaigns.report import print_runs

    campaign = _load(arguments)
    runs = expand_runs(campaign)
    check_resources(campaign, runs)
    print_runs(campaign, runs, sys.stdout)
    return 0


def campaign_status(arguments: argparse.Namespace) -> int:
    """``ekflow status OUTPUT [--runs] [--status S,...] [--only KEY=VALUE]``."""
    from ekflow.campaigns.collect import folder_status
    from ekflow.campaigns.report import print_status
    from ekflow.campaigns.store import lock_holder

    status = folder_status(arguments.output)
    if arguments.runs or arguments.status or arguments.only:
        print_run_table(status, arguments.status, arguments.only, sys.stdout)
    else:
        print_status(status, lock_holder(status.layout), arguments.output, sys.stdout)
    return EXIT_FAILED if status.problems else 0


def print_run_table(status: Any, statuses: str | None, only: Sequence[str], stream: Any) -> None:
    """One row per run: index, key, swept values, status, run time, reason (filtered)."""
    import pandas as pd

    from ekflow.campaigns.collect import STATUSES
    from solver.registry import did_you_mean

    wanted = comma_list(statuses) if statuses else None
    allowed = [*STATUSES, "corrupt"]
    for name in wanted or ():
        if name not in allowed:
            raise UsageError(f"--status: unknown status {name!r}{did_you_mean(name, allowed)}; allowed: {', '.join(allowed)}")
    keys = _selected_keys(status.campaign, status.runs, only) if only else None
    rows = []
    for run in status.runs:
        entry = status.entries.get(run.key, {})
        state = "corrupt" if run.key in status.problems else entry.get("status", "pending")
        if (wanted and state not in wanted) or (keys is not None and run.key not in keys):
            continue
        wall_time = entry.get("wall_time")
        reason = status.problems.get(run.key) or entry.get("reason") or ""
        rows.append(
            {
                "run": run.index,
                "key": run.key,
                **{name: value for name, value in run.swept.items()},
                "status": state,
                "time (s)": f"{wall_time:.2f}" if isinstance(wall_time, (int, float)) and math.isfinite(wall_time) else "",
                "reason": reason[:60],
            }
        )
    print(f"campaign {status.campaign.name}: {len(rows)} of {len(status.runs)} runs", file=stream)
    if rows:
        print(pd.DataFrame(rows).to_string(index=False), file=stream)


def campaign_collect(arguments: argparse.Namespace) -> int:
    """``ekflow collect OUTPUT``: rebuild OUTPUT/campaign.nc and manifest.json from the run files."""
    from ekflow.campaigns import collect_folder

    try:
        dataset, path, problems = collect_folder(arguments.output, command=command_line(arguments))
    except OSError as error:
        print(f"ekflow: error: {os_error(error, arguments.output)}", file=sys.stderr)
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
    """``ekflow report OUTPUT... [--out DIR] [--readme README.md]``: speed against error, stability, trends."""
    from ekflow.reports import build_report

    if arguments.out is None and len(arguments.outputs) > 1:
        raise UsageError("--out: required with several OUTPUT folders; give the report's folder")
    out = Path(arguments.out) if arguments.out is not None else Path(arguments.outputs[0])
    outcome = build_report(arguments.outputs, out, arguments.readme, command=command_line(arguments))
    written = [str(outcome.report)] + ([str(outcome.readme)] if outcome.readme else [])
    print(f"wrote {', '.join(written)} and {len(outcome.figures)} figures ({out / 'figures'})")
    return 0


def add_parsers(commands: Any) -> None:
    """The campaign commands."""
    overrides_help = "override the file: KEY=VALUE fixes a parameter, KEY=A,B or KEY=range(START,STOP[,STEP]) sweeps it, cluster.workers=N"
    run = commands.add_parser("run", help="run a campaign (a YAML sweep of a scene) on dask")
    run.add_argument("file", metavar="FILE.yaml", help="the campaign file")
    run.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help=overrides_help)
    run.add_argument("--force", action="store_true", help="run every run again (with --only: the selected ones)")
    run.add_argument("--only", action="append", default=[], metavar="KEY=VALUE", help="run only the runs with this parameter value (repeatable: all must hold)")
    run.add_argument("--failed", action="store_true", help="run again the runs that failed or diverged")
    run.add_argument(
        "--output", metavar="DIR", help="output folder, anywhere (replaces the file's output, which must lie below its folder or here)"
    )
    run.set_defaults(handler=campaign_run)
    validate = commands.add_parser("validate", help="check a campaign file and print its runs")
    validate.add_argument("file", metavar="FILE.yaml", help="the campaign file")
    validate.add_argument("overrides", nargs="*", metavar="KEY=VALUE", help=overrides_help)
    validate.set_defaults(handler=campaign_validate)
    status = commands.add_parser("status", help="the runs of a campaign folder")
    status.add_argument("output", metavar="OUTPUT", help="a campaign's output folder")
    status.add_argument("--runs", action="store_true", help="one row per run: swept values, status, run time, reason")
    status.add_argument("--status", metavar="S,...", help="only runs of these statuses (ok, failed, diverged, pending, clogged, corrupt)")
    status.add_argument("--only", action="append", default=[], metavar="KEY=VALUE", help="only runs with this parameter value (repeatable)")
    status.set_defaults(handler=campaign_status)
    collect = commands.add_parser("collect", help="rebuild OUTPUT/campaign.nc from the run files")
    collect.add_argument("output", metavar="OUTPUT", help="a campaign's output folder")
    collect.set_defaults(handler=campaign_collect)
    report = commands.add_parser("report", help="speed against error, stability and trend report of collected campaigns")
    report.add_argument("outputs", nargs="+", metavar="OUTPUT", help="campaign output folders (each with campaign.nc)")
    report.add_argument("--out", metavar="DIR", help="report folder (report.md, figures/); default: the one OUTPUT")
    report.add_argument("--readme", metavar="FILE.md", help="replace the ekflow-report block of FILE.md (README.md or docs/results.md); figures in the project's docs/figures")
    report.set_defaults(handler=report_command)
