"""Flying a campaign: its run files, its results log, resuming, and one run in a worker.

A campaign directory holds ``campaign.json`` (the spec's fingerprint, so a resume with a
different spec is refused), ``results.jsonl`` (one JSON object per finished run, appended and
flushed as each arrives, so an interrupted campaign loses at most the runs in flight) and
``runs/NAME/`` per run: ``scenario.toml`` (the run's whole scenario, flyable alone with
``hil-bench fly``) and ``metrics.json``. A run that raises is a row with its traceback; the
campaign goes on. A resume skips every run that has a row (with ``retry_errors``, only those
that flew; the last row of a run is the one that counts).
"""

from __future__ import annotations

import json
import shlex
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hil import tomltext
from hil.campaign import CampaignSpec, sample_run
from hil.errors import CampaignError, UnsafeScenario
from hil.executors import Executor

RESULTS_FILE = "results.jsonl"
STATE_FILE = "campaign.json"
SCENARIO_FILE = "scenario.toml"
#: bulky per-run outputs removed unless kept: the scenario file reproduces them
BULKY = ("trajectories.csv", "can-*.log")


@dataclass(frozen=True, slots=True)
class RunTask:
    """What a worker needs to fly one run (picklable, small). Its paths are absolute: a
    Ray worker's working directory is not the driver's."""

    index: int
    name: str
    scenario_file: str
    run_dir: str
    values: dict[str, Any]
    keep_logs: bool = False


def reproduce_command(scenario_file: str | Path, out: str | Path) -> str:
    """The one command that flies a run again on its own."""
    return (f"hil-bench fly {shlex.quote(str(scenario_file))} --no-plots "
            f"--out {shlex.quote(str(out))}")


def fly_task(task: RunTask) -> dict[str, Any]:
    """Fly one run from its scenario file; its results row, its refusal (``refused``: the
    bench's preflight check found the formation unsafe in the drawn conditions, as
    ``supervisor formation check`` would on the aircraft), or its error and traceback."""
    rec: dict[str, Any] = {"run": task.index, "name": task.name, "values": task.values,
                           "scenario": task.scenario_file}
    try:
        from hil.cli.cmd_fly import fly_scenario
        from hil.scenario import load_scenario
        from hil.sweep import Variant, row

        sc = load_scenario(task.scenario_file)
        out = Path(task.run_dir)
        metrics = fly_scenario(sc, out, plots=False, quiet=True)
        if not task.keep_logs:
            for pattern in BULKY:
                for p in out.glob(pattern):
                    p.unlink()
        rec.update(status="ok", emergency_space=sc.emergency_space,
                   row=row(Variant(sc, sc.seed, None, sc.algorithm, out), metrics))
    except UnsafeScenario as exc:  # drawn conditions the formation cannot be flown in
        rec.update(status="refused", error=str(exc).splitlines()[0])
    except Exception as exc:  # a failed run is a result, the campaign goes on
        rec.update(status="error", error=f"{type(exc).__name__}: {exc}".splitlines()[0],
                   traceback=traceback.format_exc())
    return rec


def failed_to_run(task: RunTask, exc: BaseException) -> dict[str, Any]:
    """The row of a run whose worker itself failed (a crashed process, a lost Ray node)."""
    return {"run": task.index, "name": task.name, "values": task.values,
            "scenario": task.scenario_file, "status": "error",
            "error": f"{type(exc).__name__}: {exc}".splitlines()[0],
            "traceback": "".join(traceback.format_exception(exc))}


def read_results(out: Path) -> list[dict[str, Any]]:
    """The rows of ``results.jsonl``, the last of each run (a retried run has two); a line
    cut short by an interruption is ignored."""
    path = out / RESULTS_FILE
    if not path.is_file():
        return []
    rows: dict[int, dict[str, Any]] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue
        rows[int(row["run"])] = row
    return list(rows.values())


def prepare(spec: CampaignSpec, out: Path, *, keep_logs: bool = False) -> list[RunTask]:
    """Check ``out`` holds this campaign (or nothing), draw every run (an unflyable one
    fails here, before anything flies), write each run's scenario file; returns every run's
    task, finished or not."""
    plans = [sample_run(spec, i) for i in range(spec.runs)]
    out.mkdir(parents=True, exist_ok=True)
    state = out / STATE_FILE
    mine = {"name": spec.name, "spec": spec.source, "digest": spec.digest(), "runs": spec.runs}
    if state.is_file():
        theirs = json.loads(state.read_text(encoding="utf-8"))
        if theirs.get("digest") != mine["digest"]:
            raise CampaignError(f"{out} holds another campaign ({theirs.get('spec')}, "
                                f"digest {theirs.get('digest')}); give another --out",
                                spec.source)
    state.write_text(json.dumps(mine, indent=2) + "\n", encoding="utf-8")
    tasks = []
    for plan in plans:
        run_dir = out.resolve() / "runs" / plan.name
        run_dir.mkdir(parents=True, exist_ok=True)
        path = run_dir / SCENARIO_FILE
        comment = (f"run {plan.index} of campaign {spec.name} ({spec.source}, seed "
                   f"{spec.seed}); base {spec.scenario_path}\ndrawn: "
                   + json.dumps(plan.values, default=str))
        path.write_text(tomltext.dumps(plan.data, comment), encoding="utf-8")
        tasks.append(RunTask(plan.index, plan.name, str(path), str(run_dir),
                             dict(plan.values), keep_logs))
    return tasks


def run_campaign(spec: CampaignSpec, out: Path, executor: Executor, *,
                 keep_logs: bool = False, retry_errors: bool = False,
                 on_row: Callable[[dict[str, Any], int, int], None] | None = None
                 ) -> list[dict[str, Any]]:
    """Fly every run of ``spec`` without a row in ``out`` yet (``retry_errors``: nor an ok
    row), appending each row as it arrives; ``on_row(row, done, total)`` after each.
    Returns the rows, old and new (a retried run's new row replaces its old one)."""
    tasks = prepare(spec, out, keep_logs=keep_logs)
    rows = read_results(out)
    if retry_errors:
        rows = [r for r in rows if r.get("status") in ("ok", "refused")]
    finished = {r["run"] for r in rows}
    todo = [t for t in tasks if t.index not in finished]
    done = len(tasks) - len(todo)
    path = out / RESULTS_FILE
    cut = path.is_file() and path.stat().st_size > 0 and not path.read_bytes().endswith(b"\n")
    with path.open("a", encoding="utf-8") as log:
        if cut:  # an interrupted write: end its line so the next row stands alone
            log.write("\n")
        for rec in executor.map_unordered(fly_task, todo, failed_to_run):
            log.write(json.dumps(rec, default=str) + "\n")
            log.flush()
            rows.append(rec)
            done += 1
            if on_row is not None:
                on_row(rec, done, len(tasks))
    return sorted(rows, key=lambda r: int(r["run"]))


__all__ = ["RESULTS_FILE", "SCENARIO_FILE", "RunTask", "failed_to_run", "fly_task",
           "prepare", "read_results", "reproduce_command", "run_campaign"]
