"""``elle eval PROTOCOL``: run a protocol's trials on a stack, write the report.

    elle eval table1                              # 24 generated trials (seed 0), executive driver
    elle eval table1 --seed 7 --trial 3           # replay one trial of seed 7's set
    elle eval table1 --via stages --stop-after approach
    elle eval table3 --scenario-dir my_home/      # a lab's own scenes
    elle eval table1 --json                       # one JSON object on stdout
    elle eval generate table1 --seed 5 --out DIR  # the scenario files only
    elle eval report --update-readme              # README "Evaluation" from the latest runs
"""

from __future__ import annotations

import argparse
import asyncio
import json
import signal
import sys
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from eval.harness.core import REPO, TrialResult, TrialSpec, fmt_ratio

RUNS = REPO / "runs" / "eval"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="reproduce the papers' experiments: elle eval table1|table3|retrieval2008|clickable|fetch; "
                                    "elle eval generate ...; elle eval report")
    p.add_argument("protocol", help="table1, table3, retrieval2008, clickable, fetch; or `generate`, `report`")
    p.add_argument("rest", nargs="*", help="generate: the protocol; report: the run folders to show (default: the "
                                           "newest run of each protocol, driver and scene set)")
    p.add_argument("--seed", type=int, default=0, help="the generated trial set (and every trial's seed)")
    p.add_argument("--trial", type=int, action="append", help="run only these trial indices (repeatable)")
    p.add_argument("--trials", type=int, default=None, help="run only the first N trials")
    p.add_argument("--scenario-dir", help="run over these scenario files instead of generated ones")
    p.add_argument("--scenario-file", action="append", help="run over this scenario file (repeatable)")
    p.add_argument("--via", choices=("executive", "stages"), default=None,
                   help="executive: the full stack decides (default); stages: the harness sequences 001's stages itself")
    p.add_argument("--stop-after", help="stages driver: stop after this stage (e.g. surface, approach)")
    p.add_argument("--speed", default="1.0",
                   help="the sim's real-time factor: 1.0 (default) or max; at max on a loaded 2-core machine the "
                        "services fall behind the sim and fail closed on stale odometry (a software fault)")
    p.add_argument("--out", help="run folder (default runs/eval/<protocol>-<time>); generate: where the files go")
    p.add_argument("--timeout", type=float, default=None, help="wall seconds per trial")
    p.add_argument("--fresh-stack", action="store_true",
                   help="start a new stack for every trial (on the trial's scenario) instead of resetting the sim")
    p.add_argument("--parallel", type=int, default=1, metavar="N",
                   help="run the trials on N stacks at once, each on its own port and namespace (default 1); on this "
                        "2-core machine 2 stacks finish a table sooner when each stack alone leaves a core idle "
                        "(`elle bench` the figures in the README's Evaluation section)")
    p.add_argument("--json", action="store_true", help="print one JSON object (the summary)")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--no-snapshots", action="store_true")
    p.add_argument("--update-readme", action="store_true", help="report: rewrite README's Evaluation section")
    p.add_argument("--rerun-faults", metavar="RUN_DIR",
                   help="run again the trials of RUN_DIR that ended in a software fault, and merge them into its report")
    p.add_argument("--reclassify", action="store_true",
                   help="report: re-read the failure classes of the given run folders with today's rules, rewrite their reports")
    p.set_defaults(fn=main)


def main(args: argparse.Namespace) -> int:
    if args.protocol == "generate":
        return _generate(args)
    if args.protocol == "report":
        from eval.harness.report import reclassify_run, update_readme

        if args.reclassify:
            for r in args.rest:
                print(f"{r}: {reclassify_run(Path(r), plots=not args.no_plots)} trial(s) reclassified")
            return 0
        path = update_readme(write=args.update_readme, runs=[Path(r) for r in args.rest] or None)
        print(path.read_text() if not args.update_readme else f"updated {path}")
        return 0
    from eval.protocols import get

    try:
        protocol = get(args.protocol)
    except KeyError as exc:
        print(f"elle eval: {exc.args[0]}", file=sys.stderr)
        return 2
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    parent = None
    if args.rerun_faults:   # the software-fault trials of a finished run, again; merged into its report
        parent = Path(args.rerun_faults).resolve()
        run_dir = parent / f"rerun-{stamp}"
    else:
        run_dir = Path(args.out) if args.out else RUNS / f"{protocol.name}-{stamp}"
    if not run_dir.is_absolute():
        run_dir = REPO / run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    specs = rerun_specs(parent) if parent else trial_specs(protocol, args, run_dir)
    if not specs:
        print("elle eval: no trials selected", file=sys.stderr)
        return 2
    via = args.via or protocol.default_via
    log = sys.stderr if args.json else sys.stdout
    print(f"elle eval {protocol.name}: {len(specs)} trial(s) via the {via} driver, sim speed {args.speed} -> {run_dir}",
          file=log, flush=True)
    from eval.harness.report import _commit

    commit = _commit()   # the code the trials run (a commit made while they run is not theirs)
    t0 = time.monotonic()
    results: list[TrialResult] = []
    interrupted = ""
    old_term = signal.signal(signal.SIGTERM, _interrupt)   # `kill PID` as Ctrl-C: a run in the background ignores SIGINT
    try:
        asyncio.run(run_trials(protocol, specs, via, run_dir, args, log, results))
    except KeyboardInterrupt:   # Ctrl-C or SIGTERM: the stacks are stopped, the report of the trials done so far
        interrupted = f"interrupted after {len(results)} of the {len(specs)} selected trials"
        print(f"interrupted: reporting the {len(results)} trial(s) done", file=log, flush=True)
    finally:
        signal.signal(signal.SIGTERM, old_term)
    results.sort(key=lambda r: r.spec.index)   # with --parallel they end out of order
    wall = time.monotonic() - t0
    if not results:
        return 1
    from eval.harness.report import write_report

    stacks = stack_count(args, len(specs))
    summary = write_report(protocol, results, run_dir, via=via, seed=args.seed, wall_s=wall, plots=not args.no_plots,
                           speed=str(args.speed), commit=commit, scenarios=scenario_source(args),
                           extra_meta=({"stacks": stacks} if stacks > 1 else {}) | ({"reruns": [interrupted]} if interrupted else {}))
    if parent is not None:
        summary = merge_rerun(protocol, parent, results, run_dir, commit, plots=not args.no_plots)
    if args.json:
        print(json.dumps(summary["json"]))
    else:
        print((run_dir / "report.md").read_text())
    return 0


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def _generate(args: argparse.Namespace) -> int:
    from eval.harness.generate import GENERATORS, write

    if not args.rest or args.rest[0] not in GENERATORS:
        print(f"usage: elle eval generate {{{','.join(GENERATORS)}}} --seed N --out DIR", file=sys.stderr)
        return 2
    from eval.harness.sight import user_sees

    out = Path(args.out or f"runs/eval/scenarios-{args.rest[0]}-{args.seed}")
    paths = write(args.rest[0], args.seed, out, sees=user_sees)
    print(f"{len(paths)} scenario files -> {out}")
    return 0


def rerun_specs(parent: Path) -> list[TrialSpec]:
    """The trials of a finished run that ended in a software fault (their own scenario files and seeds)."""
    data = json.loads((parent / "results.json").read_text())
    return [TrialResult.from_json(t).spec for t in data["trials"] if not t.get("paper_like", True)]


def merge_rerun(protocol, parent: Path, rerun: list[TrialResult], rerun_dir: Path, commit: str, plots: bool = True) -> dict:
    """Put the re-run trials in place of the parent run's software faults and rewrite its report,
    saying which trials were re-run, when and at which commit (a lab re-runs a trial its own
    software spoiled; a paper-like failure is never re-run)."""
    from eval.harness.report import write_report

    data = json.loads((parent / "results.json").read_text())
    meta = data["meta"]
    by_index = {r.spec.index: r for r in rerun}
    merged = [by_index.get(t["spec"]["index"]) or TrialResult.from_json(t) for t in data["trials"]]
    note = (f"trials {', '.join(str(i) for i in sorted(by_index))} re-run after software faults at {commit} "
            f"({rerun_dir.name}: {sum(not r.paper_like for r in rerun)} software fault(s) again)")
    extra = {"when": meta["when"], "reruns": meta.get("reruns", []) + [note]}
    if meta.get("reclassified"):
        extra["reclassified"] = meta["reclassified"]
    wall = meta["wall_s"] + sum(r.wall_s for r in rerun)
    return write_report(protocol, merged, parent, via=meta["via"], seed=meta["seed"], wall_s=wall, plots=plots,
                        speed=meta.get("speed", "1.0"), commit=meta["commit"], scenarios=meta.get("scenarios", ""),
                        extra_meta=extra)


def scenario_source(args) -> str:
    """What the trials ran on, for the report and the README: the generated set of a seed, or the files."""
    if args.scenario_dir:
        return f"the scenarios in {args.scenario_dir}"
    if args.scenario_file:
        return f"{len(args.scenario_file)} scenario file(s)"
    return f"generated (seed {args.seed})"


def trial_specs(protocol, args, run_dir: Path) -> list[TrialSpec]:
    """The trials: generated from the seed (written into the run folder), or the given files."""
    if args.scenario_file or args.scenario_dir:
        files = [Path(f) for f in (args.scenario_file or [])]
        if args.scenario_dir:
            files += sorted(Path(args.scenario_dir).glob("*.toml"))
        specs = [protocol.spec(i, f.resolve()) for i, f in enumerate(files)]
    else:
        from eval.harness.generate import write
        from eval.harness.sight import user_sees

        files = write(protocol.name, args.seed, run_dir / "scenarios", sees=user_sees)
        specs = [protocol.spec(i, f) for i, f in enumerate(files)]
    if args.trial:
        specs = [s for s in specs if s.index in set(args.trial)]
    if args.trials is not None:
        specs = specs[:args.trials]
    if args.stop_after:
        for s in specs:
            if args.stop_after in s.stages:
                s.stages = s.stages[:s.stages.index(args.stop_after) + 1]
    return specs


def progress_line(done: list[TrialResult], total: int, t0: float) -> str:
    ok = sum(r.success for r in done)
    sw = sum(not r.paper_like for r in done)
    el = time.monotonic() - t0
    eta = el / len(done) * (total - len(done)) if done else 0.0
    bar = "#" * len(done) + "." * (total - len(done))
    last = done[-1]
    verdict = "ok" if last.success else (last.failure or "failed")
    return (f"[{bar[:48]}] {len(done)}/{total}  successes {ok}  software faults {sw}  "
            f"{el / 60:.1f} min, ~{eta / 60:.1f} min left | trial {last.spec.index} {last.spec.case}: {verdict} ({last.wall_s:.0f} s)")


def stack_count(args, n_trials: int) -> int:
    """How many stacks a run uses: ``--parallel``, at least 1, at most one per trial."""
    return max(1, min(int(getattr(args, "parallel", 1) or 1), n_trials))


async def run_trials(protocol, specs: list[TrialSpec], via: str, run_dir: Path, args, log,
                     results: list[TrialResult] | None = None, *, make_stack=None, trial=None) -> list[TrialResult]:
    """Run the trials on ``args.parallel`` stacks (default 1), each on its own port and namespace,
    each taking the next trial when it is done with one; results in the order they end.
    ``make_stack(ident, scenario)`` / ``trial(stack, spec, snapshot_dir)``: the stack and the trial
    runner (default: EvalStack and drivers.run_trial; tests give fakes)."""
    speed = args.speed if args.speed == "max" else float(args.speed)
    results = [] if results is None else results
    queue: asyncio.Queue[TrialSpec] = asyncio.Queue()
    for spec in specs:
        queue.put_nowait(spec)
    t0 = time.monotonic()
    n = stack_count(args, len(specs))

    def done(r: TrialResult) -> None:
        results.append(r)
        (run_dir / "results.partial.json").write_text(json.dumps([x.to_json() for x in results], default=str))
        print(progress_line(results, len(specs), t0), file=log, flush=True)

    if make_stack is None or trial is None:
        from eval.harness.drivers import run_trial
        from eval.harness.stack import EvalStack

        # the stages driver is the executive itself: the stack runs without one (its monitors would act on the robot too)
        dirs = tuple(sorted({str(Path(s.scenario).resolve().parent) for s in specs if Path(s.scenario).suffix == ".toml"}))
        timeout = args.timeout or protocol.trial_timeout_s
        make_stack = make_stack or (lambda ident, scenario: EvalStack(
            run_dir, scenario, protocol.executive_config, speed=speed, without=("executive",) if via == "stages" else (),
            scenario_dirs=dirs, ident=ident))
        trial = trial or (lambda stack, spec, snap: run_trial(stack, stack.truth, protocol, spec, via, timeout,
                                                              snapshot_dir=snap))
    await asyncio.gather(*(_stack_worker(i, queue, args, log, done, make_stack, trial, run_dir) for i in range(n)))
    return results


async def _stack_worker(ident: int, queue: "asyncio.Queue[TrialSpec]", args, log, done, make_stack, trial,
                        run_dir: Path) -> None:
    """One stack: started on the scenario of the first trial it takes, then the next trial from the
    queue until it is empty (a stack whose services died or restarted is restarted first)."""
    if queue.empty():
        return
    spec: TrialSpec | None = queue.get_nowait()
    stack = make_stack(ident, spec.scenario)
    try:
        await stack.start()
        while spec is not None:
            why = await stack.health()
            if args.fresh_stack and not stack.fresh:
                stack.scenario = spec.scenario
                await stack.restart()
            elif why:
                print(f"  stack {ident}: not healthy ({why}): restarting it", file=log, flush=True)
                await stack.restart()
            snap = None if args.no_snapshots else run_dir / "snapshots" / f"trial{spec.index:02d}"
            done(await trial(stack, spec, snap))
            spec = None if queue.empty() else queue.get_nowait()
    finally:
        await stack.stop()


def tally(results: list[TrialResult]) -> str:
    return fmt_ratio(sum(r.success for r in results), sum(r.paper_like for r in results))


__all__ = ["register", "main", "trial_specs", "run_trials", "progress_line"]


def _json_default(o: Any) -> Any:
    return str(o)
