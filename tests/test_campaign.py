"""Campaigns (issue 14): reproducible sampling, bad specs, resume, raising runs, reproducers,
and the executors (local pool, serial, and Ray's batching, bounds and collection on a fake
module, where a real cluster cannot show them; the real cluster is tests/test_campaign_ray.py)."""

from __future__ import annotations

import json
import math
import re
import shlex
import shutil
import socket
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar

import pytest

from hil import campaign_run
from hil.campaign import load_spec, sample_run
from hil.campaign_report import summarise, text, wilson
from hil.campaign_run import RESULTS_FILE, read_results, run_campaign
from hil.cli.main import main
from hil.errors import CampaignError, ExecutorError
from hil.executors import Executor, LocalPoolExecutor, RayExecutor, SerialExecutor, check_address
from hil.scenario import load_scenario

T = TypeVar("T")
R = TypeVar("R")

FACTORS = """
fdm = "pointmass"
duration_s = 20
join_s = 8
"formation.count" = 3
"wind.speed" = { uniform = [0, 8] }
"wind.from_deg" = { uniform = [0, 360] }
"link.latency_s" = { normal = [0.3, 0.2], min = 0, max = 1.5 }
"link.loss" = { uniform = [0, 0.3] }
algorithm = { choice = ["thesis", "predictive"] }
"faults[1].at_s" = { uniform = [10, 14] }
"faults[1].duration_s" = { uniform = [1, 4] }
"""


def write_spec(d: Path, runs: int = 3, seed: int = 7, factors: str = FACTORS,
               extra: str = "", name: str = "t") -> Path:
    d.mkdir(parents=True, exist_ok=True)
    p = d / f"{name}.toml"
    p.write_text(f'[campaign]\nname = "{name}"\nscenario = "v3_weather_faults"\nruns = {runs}\n'
                 f"seed = {seed}\n{extra}\n[factors]\n{factors}", encoding="utf-8")
    return p


def test_sampling_is_reproducible_per_run_and_each_run_file_is_its_scenario(
        tmp_path: Path) -> None:
    spec = load_spec(write_spec(tmp_path, runs=5))
    first = [sample_run(spec, i).values for i in range(5)]
    assert first == [sample_run(spec, i).values for i in range(5)]
    # a run does not depend on how many runs there are
    longer = load_spec(write_spec(tmp_path / "b", runs=50))
    assert [sample_run(longer, i).values for i in range(5)] == first
    other = load_spec(write_spec(tmp_path / "c", runs=5, seed=8))
    assert [sample_run(other, i).values for i in range(5)] != first
    for v in first:
        assert 0 <= v["wind.speed"] <= 8 and 0 <= v["link.latency_s"] <= 1.5
        assert v["algorithm"] in ("thesis", "predictive") and isinstance(v["seed"], int)
    assert len({v["seed"] for v in first}) == 5 and len({v["wind.speed"] for v in first}) == 5
    assert all(0 < v["seed"] < 20_000_000 for v in first)  # JSBSim takes seed * 100 + id
    tasks = campaign_run.prepare(spec, tmp_path / "out")
    for t, v in zip(tasks, first, strict=True):
        sc = load_scenario(t.scenario_file)
        assert sc.seed == v["seed"] and sc.algorithm == v["algorithm"] and sc.fdm == "pointmass"
        assert sc.latency_s == v["link.latency_s"] and sc.loss == v["link.loss"]
        n, e, _ = sc.wind_ned
        assert math.hypot(n, e) == pytest.approx(v["wind.speed"])
        assert math.degrees(math.atan2(-e, -n)) % 360 == pytest.approx(v["wind.from_deg"])
        blackout = sc.faults[1]
        assert blackout.at_s == v["faults[1].at_s"]
        assert blackout.until_s == pytest.approx(v["faults[1].at_s"] + v["faults[1].duration_s"])


@pytest.mark.parametrize(("factors", "extra", "key"), [
    ('"wind.sped" = { uniform = [0, 8] }', "", "factors.wind.sped"),
    ('"link.latency_s" = { uniform = [-1, 1] }', "", "factors.link.latency_s"),
    ('"link.loss" = { uniform = [0, 1.5] }', "", "factors.link.loss"),
    ('"link.latency_s" = { normal = [0.1, 0.5] }', "", "factors.link.latency_s"),
    ('"link.jitter_s" = { uniform = [0.5, 0.1] }', "", "factors.link.jitter_s"),
    ('"faults[9].at_s" = { uniform = [1, 2] }', "", "factors.faults[9].at_s"),
    ('"formation.count" = { choice = [] }', "", "factors.formation.count"),
    ('"link.loss" = { uniform = [0, 0.1], max = 3 }', "", "factors.link.loss.max"),
    ('algorithm = { choice = ["thesis", "mpc"] }', "", "factors.algorithm"),
    ("", "workers = 3", "campaign.workers"),
    ("seed = { uniform = [1, 30000000] }", "", "factors.seed"),
])
def test_a_bad_spec_is_one_line_naming_file_and_key_exit_2_nothing_started(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], factors: str, extra: str,
        key: str) -> None:
    spec = write_spec(tmp_path, factors=factors, extra=extra)
    out = tmp_path / "out"
    assert main(["campaign", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(spec) in err and key in err, err
    assert not out.exists()


def test_ray_not_installed_is_one_line_exit_2(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    out = tmp_path / "out"
    assert main(["campaign", str(write_spec(tmp_path)), "--out", str(out), "--ray",
                 "auto"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ray is not installed" in err
    assert not out.exists()


def test_a_ray_address_is_probed_before_ray_is_asked_to_connect(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    with socket.socket() as listening:  # a port that answers: passes
        listening.bind(("127.0.0.1", 0))
        listening.listen()
        port = listening.getsockname()[1]
        check_address(f"127.0.0.1:{port}")
        check_address(f"ray://127.0.0.1:{port}")
    check_address("auto")  # never probed: ray.init starts or finds the local one
    for bad in ("127.0.0.1", "host:port", ":6379", "127.0.0.1:70000"):
        with pytest.raises(ExecutorError, match=f"--ray {re.escape(bad)}: not auto nor HOST"):
            check_address(bad)
    with pytest.raises(ExecutorError, match=rf"127\.0\.0\.1:{port}: cannot connect .*"
                                            rf"nothing answers on 127\.0\.0\.1:{port}") as e:
        check_address(f"127.0.0.1:{port}", timeout_s=1.0)
    assert "\n" not in str(e.value)
    monkeypatch.setenv("RAY_ADDRESS", f"127.0.0.1:{port}")  # what auto would connect to
    with pytest.raises(ExecutorError, match=rf"--ray auto \(RAY_ADDRESS=127\.0\.0\.1:{port}\): "
                                            "cannot connect"):
        check_address("auto", timeout_s=1.0)


class FakeRay:
    """Just enough of ``ray`` to drive :class:`RayExecutor`: a streaming remote task is a
    generator run a step at a time as the driver takes its next result; ``wait`` returns the
    newest first (so collection is out of order)."""

    def __init__(self, cpus: int = 1, refuse: bool = False) -> None:
        self.cpus, self.refuse = cpus, refuse
        self.live: list[Any] = []
        self.batches: list[list[Any]] = []
        self.most_in_flight = 0
        self.shut = False

    def init(self, address: str | None, **_: Any) -> None:
        if self.refuse:
            raise ConnectionError(f"Could not find any running Ray instance at {address}.\n"
                                  "more text")

    def cluster_resources(self) -> dict[str, float]:
        return {"CPU": float(self.cpus)}

    def remote(self, **options: Any) -> Callable[[Callable[..., Any]], Any]:
        assert options == {"num_returns": "streaming"}
        fake = self

        class Gen:
            def __init__(self, it: Iterator[Any]) -> None:
                self.it = it

            def __next__(self) -> tuple[str, Any]:
                try:
                    return ("ok", next(self.it))
                except StopIteration:
                    fake.live.remove(self)
                    raise
                except Exception as exc:  # the task failed: its next ref holds the error
                    fake.live.remove(self)
                    return ("error", exc)

        def wrap(fn: Callable[..., Any]) -> Any:
            class Remote:
                def remote(self, *args: Any) -> Gen:
                    fake.batches.append(list(args[1]))
                    gen = Gen(fn(*args))
                    fake.live.append(gen)
                    fake.most_in_flight = max(fake.most_in_flight, len(fake.live))
                    return gen
            return Remote()
        return wrap

    def wait(self, refs: list[Any], num_returns: int) -> tuple[list[Any], list[Any]]:
        assert num_returns == 1
        return [refs[-1]], refs[:-1]

    def get(self, ref: tuple[str, Any]) -> Any:
        kind, value = ref
        if kind == "error":
            raise value
        return value

    def shutdown(self) -> None:
        self.shut = True


def test_ray_backend_batches_bounds_in_flight_and_collects_everything() -> None:
    fake = FakeRay(cpus=1)
    with RayExecutor("auto", batch=2, ray_module=fake, runtime_env={}) as ex:
        got = list(ex.map_unordered(lambda x: x * 10, list(range(7)), lambda t, e: -1))
    assert sorted(got) == [x * 10 for x in range(7)] and got != sorted(got)
    assert [len(b) for b in fake.batches] == [2, 2, 2, 1] and fake.most_in_flight <= 2
    assert fake.shut
    flown: list[int] = []  # each run is handed on as it is flown, not with its batch
    with RayExecutor("auto", batch=4, ray_module=FakeRay(cpus=1), runtime_env={}) as ex:
        results = ex.map_unordered(lambda x: flown.append(x) or x, list(range(8)),
                                   lambda t, e: -1)
        assert next(results) == 4 and flown == [4]
        assert sorted([4, *results]) == list(range(8))
    auto = RayExecutor("auto", ray_module=FakeRay(cpus=4), runtime_env={})
    assert auto.batch_size(10) == 1 and auto.batch_size(1000) == 16
    with pytest.raises(ExecutorError, match=r"--ray 10\.0\.0\.9:6379: cannot connect") as e:
        RayExecutor("10.0.0.9:6379", ray_module=FakeRay(refuse=True), probe=lambda a: None,
                    runtime_env={})
    assert "\n" not in str(e.value)


def test_ray_backend_records_the_runs_a_failed_batch_had_not_flown() -> None:
    def boom(x: int) -> int:
        if x in (2, 4):
            raise OSError("node lost")
        return x
    with RayExecutor("auto", batch=3, ray_module=FakeRay(), runtime_env={}) as ex:
        got = list(ex.map_unordered(boom, [1, 2, 3, 4], lambda t, e: (t, str(e))))
    assert sorted(got, key=str) == sorted([1, (2, "node lost"), (3, "node lost"),
                                           (4, "node lost")], key=str)


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A three-run campaign flown on the local pool (its spec, its directory)."""
    d = tmp_path_factory.mktemp("campaign")
    spec = write_spec(d)
    out = d / "out"
    with LocalPoolExecutor(2) as ex:
        run_campaign(load_spec(spec), out, ex)
    return spec, out


def test_a_campaign_writes_a_row_and_metrics_per_run(flown: tuple[Path, Path]) -> None:
    _, out = flown
    rows = read_results(out)
    assert sorted(r["run"] for r in rows) == [0, 1, 2]
    assert all(r["status"] == "ok" for r in rows), [r.get("error") for r in rows]
    for r in rows:
        d = out / "runs" / r["name"]
        assert (d / "metrics.json").is_file() and (d / "scenario.toml").is_file()
        assert not list(d.glob("can-*.log")) and not (d / "trajectories.csv").exists()
        assert r["row"]["seed"] == r["values"]["seed"]


def test_the_printed_command_reproduces_a_runs_metrics(
        flown: tuple[Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    _, out = flown
    rows = read_results(out)
    summary = summarise(rows, out)
    worst = summary["worst"][0]
    assert worst["reproduce"] in text(summary, "t")
    argv = shlex.split(worst["reproduce"])
    assert argv[:2] == ["hil-bench", "fly"]
    assert main(argv[1:]) == 0
    capsys.readouterr()
    repro = Path(argv[argv.index("--out") + 1])
    mine = json.loads((out / "runs" / worst["name"] / "metrics.json").read_text())
    again = json.loads((repro / "metrics.json").read_text())
    for m in (mine, again):  # how long the flight took on the wall clock differs, nothing else
        del m["wall_s"], m["real_time_factor"]
    assert again == mine
    shutil.rmtree(repro)


class Recording(Executor):
    """Hands back rows made up from the task, and records which tasks it was given."""

    def __init__(self) -> None:
        self.given: list[int] = []

    def map_unordered(self, fn: Callable[[T], R], tasks: Sequence[T],
                      on_error: Callable[[T, BaseException], R]) -> Iterator[R]:
        for t in tasks:
            self.given.append(t.index)  # type: ignore[attr-defined]
            yield on_error(t, RuntimeError("not flown"))


def test_an_interrupted_campaign_resumes_and_skips_finished_runs(
        flown: tuple[Path, Path], tmp_path: Path) -> None:
    spec, out = flown
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    lines = (copy / RESULTS_FILE).read_text().splitlines()
    keep = json.loads(lines[1])
    (copy / RESULTS_FILE).write_text(lines[1] + "\n" + lines[0][:40])  # cut mid-write
    ex = Recording()
    rows = run_campaign(load_spec(spec), copy, ex)
    assert sorted(ex.given) == sorted({0, 1, 2} - {keep["run"]})
    assert sorted(r["run"] for r in rows) == [0, 1, 2]
    assert [r for r in rows if r["run"] == keep["run"]] == [keep]
    again = Recording()
    run_campaign(load_spec(spec), copy, again)
    assert again.given == []
    other = write_spec(tmp_path / "other", seed=99)
    with pytest.raises(CampaignError, match="holds another campaign"):
        run_campaign(load_spec(other), copy, Recording())


def test_a_raising_run_is_recorded_with_its_traceback_and_the_campaign_goes_on(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import hil.cli.cmd_fly as cmd_fly

    real = cmd_fly.fly_scenario

    def flaky(sc: Any, out: Path, **kw: Any) -> Any:
        if sc.name.endswith("-00001"):
            raise RuntimeError("the flight model diverged (injected)")
        return real(sc, out, **kw)

    monkeypatch.setattr(cmd_fly, "fly_scenario", flaky)
    spec = write_spec(tmp_path, factors=FACTORS.replace("duration_s = 20", "duration_s = 12"))
    rows = run_campaign(load_spec(spec), tmp_path / "out", SerialExecutor())
    assert [r["status"] for r in rows] == ["ok", "error", "ok"]
    bad = rows[1]
    assert bad["error"] == "RuntimeError: the flight model diverged (injected)"
    assert "Traceback" in bad["traceback"] and "flaky" in bad["traceback"]
    summary = summarise(rows, tmp_path / "out")
    assert summary["errors"] == 1 and summary["errored"][0]["name"] == bad["name"]
    assert "runs that raised" in text(summary, "t")


def test_the_summary_counts_failures_with_intervals_and_lists_the_worst_first() -> None:
    def r(i: int, algo: str, losses: int, sep: float, splits: int) -> dict[str, Any]:
        return {"run": i, "name": f"t-{i:05d}", "status": "ok", "scenario": f"s{i}.toml",
                "emergency_space": 10.0, "values": {},
                "row": {"algorithm": algo, "losses": losses, "min_sep_after_join": sep,
                        "splits": splits, "straight_rms": 1.0 + i, "turn_rms": 2.0}}
    rows = [r(0, "thesis", 1, 30.0, 0), r(1, "thesis", 0, 8.0, 1), r(2, "predictive", 0, 25.0, 0),
            r(3, "predictive", 0, math.inf, 0)]
    s = summarise(rows, Path("d"), worst=2)
    assert s["rates"]["all"]["formation loss"]["count"] == 1
    assert s["rates"]["all"]["below emergency space"]["count"] == 1
    assert s["rates"]["all"]["any"]["count"] == 2 and s["rates"]["predictive"]["any"]["count"] == 0
    assert [w["name"] for w in s["worst"]] == ["t-00001", "t-00000"]
    lo, hi = wilson(0, 30)
    assert lo == 0.0 and 0.10 < hi < 0.12
    assert s["distributions"]["straight_rms"]["max"] == 4.0


def test_the_summary_gives_re_form_time_percentiles_a_run_never_re_formed_counting() -> None:
    def r(i: int, after: float | None) -> dict[str, Any]:
        return {"run": i, "name": f"t-{i:05d}", "status": "ok", "scenario": f"s{i}.toml",
                "emergency_space": 10.0, "values": {},
                "row": {"algorithm": "predictive", "losses": 0, "min_sep_after_join": 30.0,
                        "splits": int(after is not None), "straight_rms": 1.0,
                        "turn_rms": 2.0, "one_formation_after_s": after}}
    # 20 runs that split and re-formed 1..20 s after the radio came back, 5 that never split
    rows = [r(i, float(i)) for i in range(1, 21)] + [r(i, None) for i in range(21, 26)]
    rf = summarise(rows, Path("d"))["reform_s"]
    assert (rf["runs"], rf["never"]) == (20, 0)
    assert (rf["p50"], rf["p95"], rf["p99"], rf["max"]) == (10.0, 19.0, 20.0, 20.0)
    # one that never re-formed is the worst, not left out
    never = summarise([*rows, r(26, math.inf)], Path("d"))
    rf = never["reform_s"]
    assert (rf["runs"], rf["never"], rf["p50"], rf["p95"]) == (21, 1, 11.0, 20.0)
    assert math.isinf(rf["p99"]) and math.isinf(rf["max"])
    assert ("re-form after a split (s from the radio back): 21 of 26 runs split, 1 never "
            "re-formed; p50 11.0, p95 20.0, p99 never, max never") in text(never, "t")
    calm = summarise([r(0, None)], Path("d"))
    assert calm["reform_s"]["runs"] == 0 and "no run split" in text(calm, "t")


@pytest.mark.parametrize("name", ["thesis_widened", "weather_faults"])
def test_shipped_campaigns_load_and_every_run_is_flyable(name: str) -> None:
    from hil.campaign import resolve_campaign

    spec = load_spec(resolve_campaign(name))
    assert spec.runs == 1000 and spec.factors
    for i in range(0, spec.runs, 50):
        data = sample_run(spec, i).data
        assert data["name"] == f"{name}-{i:05d}"


def test_a_fault_moved_and_lengthened_together_is_checked_together(tmp_path: Path) -> None:
    # base blackout 95-101 s: at_s up to 130 is fine only because duration_s moves until_s
    both = '"faults[1].at_s" = { uniform = [70, 130] }\n"faults[1].duration_s" = 5\n'
    spec = load_spec(write_spec(tmp_path, factors=both))
    assert sample_run(spec, 0).data["faults"][1]["until_s"] > 70
    with pytest.raises(CampaignError, match=r"factors\.faults\[1\]\.at_s: .*reaches 130"):
        load_spec(write_spec(tmp_path / "alone",
                             factors='"faults[1].at_s" = { uniform = [70, 130] }\n'))


def test_report_summarises_a_directory_again_and_breaks_failures_down_by_factor(
        flown: tuple[Path, Path], capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _, out = flown
    assert main(["campaign", "report", str(out)]) == 0
    shown = capsys.readouterr().out
    assert shown.startswith("campaign t: 3 runs, 3 flown, 0 raised")
    assert "failed by algorithm:" in shown and "failed by wind.speed:" in shown
    assert (out / "summary.txt").read_text().strip() == shown.strip()
    assert (out / "min_separation.png").stat().st_size > 1000
    assert (out / "separation_vs_wind_speed.png").is_file() and "plots: " in shown
    assert main(["campaign", "report", str(tmp_path)]) == 2
    assert "not a campaign directory" in capsys.readouterr().err


def test_breakdown_bands_numbers_and_groups_choices() -> None:
    from hil.campaign_report import breakdown

    def r(speed: float, algo: str, losses: int) -> dict[str, Any]:
        return {"status": "ok", "emergency_space": 10.0,
                "values": {"wind.speed": speed, "algorithm": algo},
                "row": {"losses": losses, "min_sep_after_join": 30.0, "splits": 0}}
    rows = [r(float(s), "thesis" if s % 2 else "predictive", int(s >= 8)) for s in range(10)]
    bands = breakdown(rows, "wind.speed")
    assert [g["runs"] for g in bands] == [3, 2, 2, 3]
    assert [g["failed"] for g in bands] == [0, 0, 0, 2] and bands[0]["band"] == "0 to 2.25"
    algos = breakdown(rows, "algorithm")
    assert [(g["band"], g["runs"], g["failed"]) for g in algos] == [
        ("predictive", 5, 1), ("thesis", 5, 1)]


def test_the_local_pool_records_runs_whose_worker_died_and_goes_on() -> None:
    import os

    with LocalPoolExecutor(1) as ex:  # os._exit kills the worker running it
        got = list(ex.map_unordered(os._exit, [3], lambda t, e: (t, type(e).__name__)))
        assert got == [(3, "BrokenProcessPool")]
        assert sorted(ex.map_unordered(abs, [-1, -2], lambda t, e: None)) == [1, 2]


def test_retry_errors_flies_the_runs_that_raised_again_and_their_new_row_counts(
        flown: tuple[Path, Path], tmp_path: Path) -> None:
    spec, out = flown
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    rows = read_results(copy)
    bad = {**rows[0], "status": "error", "error": "RuntimeError: x", "row": None}
    with (copy / RESULTS_FILE).open("a") as f:
        f.write(json.dumps(bad) + "\n")
    assert [r["status"] for r in read_results(copy) if r["run"] == bad["run"]] == ["error"]
    plain = Recording()
    run_campaign(load_spec(spec), copy, plain)
    assert plain.given == []
    retry = Recording()
    again = run_campaign(load_spec(spec), copy, retry, retry_errors=True)
    assert retry.given == [bad["run"]] and len(again) == 3
    latest = {r["run"]: r for r in read_results(copy)}
    assert latest[bad["run"]]["error"] == "RuntimeError: not flown"


def test_the_progress_line_has_a_bar_the_rate_and_the_time_left() -> None:
    from hil.cli.cmd_campaign import progress_line

    line = progress_line(10, 40, 5, 1, 60.0)  # 5 new runs in a minute, 30 to go: 6 min
    assert line.startswith("[" + "#" * 7 + "." * 23 + "] 10/40 runs (1 raised)")
    assert "300 runs/h" in line and line.endswith("ETA 0h06m00s")
    assert progress_line(0, 40, 0, 0, 0.0).endswith("ETA -")


def test_compare_puts_campaigns_side_by_side(
        flown: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, out = flown
    other = tmp_path / "other"
    shutil.copytree(out, other)
    rows = read_results(other)
    broken = {**rows[0], "row": {**rows[0]["row"], "losses": 2}}
    with (other / RESULTS_FILE).open("a") as f:
        f.write(json.dumps(broken) + "\n")
    assert main(["campaign", "compare", str(out), str(other)]) == 0
    shown = capsys.readouterr().out.splitlines()
    loss = next(line for line in shown if line.strip().startswith("formation loss"))
    assert loss.split()[2] == "0.0" and loss.split()[5] == "33.3", loss
    assert main(["campaign", "compare", str(out)]) == 2
    assert "two or more" in capsys.readouterr().err


def test_a_run_the_preflight_refuses_is_counted_apart_not_as_an_error(
        tmp_path: Path) -> None:
    """Drawn conditions the formation cannot be flown safely in (30 m slots in 10 m/s of
    turbulent wind on a 1 s link) are refused before flight, as 'supervisor formation check'
    would on the aircraft: a refusal row, no flight, neither an error nor a failure rate."""
    factors = FACTORS.replace("duration_s = 20", "duration_s = 12") + (
        '"formation.spacing" = { choice = [30.0, 60.0] }\n"link.latency_s" = 1.0\n'
        '"faults[0].value" = 3.0\n')
    factors = factors.replace('"link.latency_s" = { normal = [0.3, 0.2], min = 0, max = 1.5 }\n',
                              "").replace('"wind.speed" = { uniform = [0, 8] }',
                                          '"wind.speed" = 10.0\n"wind.turbulence" = 2.0')
    rows = run_campaign(load_spec(write_spec(tmp_path, runs=4, factors=factors)),
                        tmp_path / "out", SerialExecutor())
    by = {r["values"]["formation.spacing"]: r["status"] for r in rows}
    assert by == {30.0: "refused", 60.0: "ok"}, [(r["values"], r["status"]) for r in rows]
    refused = next(r for r in rows if r["status"] == "refused")
    assert "cannot be flown safely" in refused["error"] and "traceback" not in refused
    assert not (tmp_path / "out" / "runs" / refused["name"] / "metrics.json").exists()
    s = summarise(rows, tmp_path / "out")
    assert s["refused"] == sum(r["status"] == "refused" for r in rows) and s["errors"] == 0
    assert s["rates"]["all"]["runs"] == s["ok"]
    assert "refused before flight" in text(s, "t") and refused["name"] in text(s, "t")
