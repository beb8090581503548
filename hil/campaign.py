"""Campaign specs: a base scenario, distributions over its keys, and reproducible sampling.

One flight proves little; a formation supervisor is judged by its failure rate over the
conditions it will meet. A campaign spec (TOML) names a base scenario, ``runs = N`` and a
campaign ``seed``, and under ``[factors]`` a distribution for each scenario key it varies::

    [campaign]
    scenario = "v3_weather_faults"   # shipped name, or a path relative to the spec
    runs = 200
    seed = 7

    [factors]
    "wind.speed" = { uniform = [0, 10] }
    "link.latency_s" = { normal = [0.5, 0.3], min = 0, max = 3 }
    "formation.count" = { choice = [3, 4, 5] }
    "faults[1].duration_s" = { uniform = [2, 20] }   # a fault's length: until_s = at_s + it
    fdm = "pointmass"                                # a plain value: fixed

A factor key is a scenario key as the scenario file spells it (``section.key``, a top-level
key, ``faults[i].key``, ``leader.legs[i].key``, ``wind.changes[i].key``). Run ``i`` draws
each factor from its own generator seeded by ``(campaign seed, i, key)``, so a run's scenario
does not depend on how many runs there are or which other factors exist, and every run is a
plain scenario file that ``hil-bench fly`` flies alone. Bad specs fail before anything flies,
with one line naming the file and the key (:class:`hil.errors.CampaignError`).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import random
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hil import scenario as scn
from hil.errors import CampaignError
from supervisor.errors import ScenarioError

CAMPAIGN_DIR = Path(__file__).resolve().parent / "campaigns"
KINDS = ("uniform", "normal", "choice", "fixed")
_CAMPAIGN = {"name", "scenario", "runs", "seed"}
_TOP_FACTORS = {"duration_s", "seed", "algorithm", "fdm", "join_s"}
#: The keys a factor may set, by the table they are in (``[]``: an element of an array).
FACTOR_KEYS: dict[str, frozenset[str]] = {
    "formation": frozenset(scn._FORMATION - {"file"}),
    "start": frozenset(scn._START),
    "link": frozenset(scn._LINK),
    "wind": frozenset(scn._WIND - {"changes"}),
    "autopilot": frozenset(scn._AUTOPILOT - {"aircraft"}),
    "leader": frozenset(scn._LEADER - {"legs"}),
    "faults[]": frozenset((scn._FAULT - {"kind"}) | {"duration_s"}),
    "leader.legs[]": frozenset(scn._LEG),
    "wind.changes[]": frozenset(scn._WIND_CHANGE),
}
_INT_KEYS = {"seed", "formation.count"}
_PATH = re.compile(r"^(?:(faults)\[(\d+)\]|(leader)\.(legs)\[(\d+)\]|(wind)\.(changes)\[(\d+)\]"
                   r"|([a-z_]+))(?:\.([a-z_]+))?$")
#: flight seeds are drawn below this: the bench seeds aircraft ``i``'s JSBSim with
#: ``seed * 100 + i``, which JSBSim takes only below 2**31 - 2
MAX_SEED = 20_000_000
#: a normal without clamps is checked this many sigmas out
_SIGMAS = 6.0


@dataclass(frozen=True, slots=True)
class Distribution:
    """How one factor is drawn: ``uniform`` (lo, hi), ``normal`` (mean, sigma; clamped to
    [lo, hi]), ``choice`` (one of the values, equally likely) or ``fixed`` (the value)."""

    kind: str
    args: tuple[Any, ...]
    lo: float = -math.inf
    hi: float = math.inf
    integer: bool = False

    def draw(self, rng: random.Random) -> Any:
        """One value."""
        if self.kind == "fixed":
            return self.args[0]
        if self.kind == "choice":
            return self.args[rng.randrange(len(self.args))]
        if self.kind == "uniform":
            a, b = self.args
            if self.integer:
                return rng.randint(int(a), int(b))
            return a + (b - a) * rng.random()
        v = min(self.hi, max(self.lo, rng.gauss(*self.args)))
        return round(v) if self.integer else v

    def extremes(self) -> list[Any]:
        """The values the scenario must accept for every draw to be flyable."""
        if self.kind == "fixed":
            return [self.args[0]]
        if self.kind == "choice":
            return list(self.args)
        if self.kind == "uniform":
            return list(self.args)
        mu, sigma = self.args
        vals = [max(self.lo, mu - _SIGMAS * sigma), min(self.hi, mu + _SIGMAS * sigma)]
        return [round(v) for v in vals] if self.integer else vals

    def middle(self) -> Any:
        """A typical value (the others' value while one factor's extremes are checked)."""
        if self.kind in ("fixed", "choice"):
            return self.args[0]
        if self.kind == "uniform":
            m = (self.args[0] + self.args[1]) / 2
        else:
            m = min(self.hi, max(self.lo, self.args[0]))
        return round(m) if self.integer else m

    def describe(self) -> str:
        """As the spec wrote it, for messages."""
        if self.kind in ("fixed", "choice"):
            return f"{self.kind} {list(self.args) if self.kind == 'choice' else self.args[0]!r}"
        text = f"{self.kind} [{self.args[0]:g}, {self.args[1]:g}]"
        if self.kind == "normal" and (math.isfinite(self.lo) or math.isfinite(self.hi)):
            text += f" clamped to [{self.lo:g}, {self.hi:g}]"
        return text


@dataclass(frozen=True, slots=True)
class CampaignSpec:
    """A validated campaign: its base scenario's TOML data and the factors it varies."""

    name: str
    source: str
    scenario_path: Path
    base: dict[str, Any]
    runs: int
    seed: int
    factors: tuple[tuple[str, Distribution], ...]

    def digest(self) -> str:
        """A fingerprint of what the runs are drawn from: a campaign directory holds the
        runs of one spec, so resuming with another is refused."""
        blob = json.dumps({"base": self.base, "seed": self.seed,
                           "factors": [[k, d.kind, list(d.args), d.lo, d.hi, d.integer]
                                       for k, d in self.factors]},
                          sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True, slots=True)
class RunPlan:
    """Run ``index`` of a campaign: its drawn factor values and its whole scenario data."""

    index: int
    name: str
    values: dict[str, Any]
    data: dict[str, Any]


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def parse_distribution(raw: Any, key: str, source: str) -> Distribution:
    """A factor's table (or a plain value: fixed) as a :class:`Distribution`."""
    where = f"factors.{key}"
    integer = key in _INT_KEYS or key.endswith(".aircraft")
    if not isinstance(raw, dict):
        return Distribution("fixed", (raw,), integer=integer)
    kinds = [k for k in raw if k in KINDS]
    if len(kinds) != 1:
        raise CampaignError(f"{where}: give exactly one of {', '.join(KINDS)}", source)
    kind = kinds[0]
    extra = set(raw) - {kind} - ({"min", "max"} if kind == "normal" else set())
    if extra:
        raise CampaignError(f"{where}.{sorted(extra)[0]}: not a key of a {kind} distribution",
                            source)
    v = raw[kind]
    if kind == "fixed":
        return Distribution("fixed", (v,), integer=integer)
    if kind == "choice":
        if not isinstance(v, list) or not v:
            raise CampaignError(f"{where}.choice: must be a non-empty array of values", source)
        return Distribution("choice", tuple(v), integer=integer)
    if not isinstance(v, list) or len(v) != 2 or not all(_is_number(x) for x in v):
        names = "[lo, hi]" if kind == "uniform" else "[mean, sigma]"
        raise CampaignError(f"{where}.{kind}: must be two finite numbers {names}, got {v!r}",
                            source)
    a, b = float(v[0]), float(v[1])
    if kind == "uniform":
        if a > b:
            raise CampaignError(f"{where}.uniform: lo {a:g} is above hi {b:g}", source)
        return Distribution("uniform", (a, b), a, b, integer)
    if b < 0:
        raise CampaignError(f"{where}.normal: sigma {b:g} is negative", source)
    lo, hi = raw.get("min", -math.inf), raw.get("max", math.inf)
    for name, x in (("min", lo), ("max", hi)):
        if name in raw and not _is_number(x):
            raise CampaignError(f"{where}.{name}: must be a finite number, got {x!r}", source)
    if lo > hi:
        raise CampaignError(f"{where}.min: {lo:g} is above max {hi:g}", source)
    return Distribution("normal", (a, b), float(lo), float(hi), integer)


def _flatten(table: dict[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict) and not set(v) & set(KINDS):
            out.extend(_flatten(v, key))
        else:
            out.append((key, v))
    return out


def _split(key: str, base: dict[str, Any], source: str) -> tuple[list[str | int], str]:
    """A factor key as a path into the scenario data, checked against what may be set."""
    m = _PATH.match(key)
    where = f"factors.{key}"
    if not m:
        raise CampaignError(f"{where}: unknown factor (give a scenario key such as "
                            "wind.speed, link.latency_s or faults[0].at_s)", source)
    g = m.groups()
    if g[0] or g[2] or g[5]:
        if g[0]:
            table, arr, idx, items = "faults[]", ["faults"], int(g[1]), base.get("faults", [])
        elif g[2]:
            table, arr, idx = "leader.legs[]", ["leader", "legs"], int(g[4])
            items = base.get("leader", {}).get("legs", [])
        else:
            table, arr, idx = "wind.changes[]", ["wind", "changes"], int(g[7])
            items = base.get("wind", {}).get("changes", [])
        name = g[9]
        if name is None or name not in FACTOR_KEYS[table]:
            raise CampaignError(f"{where}: unknown factor (keys of {table}: "
                                f"{', '.join(sorted(FACTOR_KEYS[table]))})", source)
        if not isinstance(items, list) or idx >= len(items):
            n = len(items) if isinstance(items, list) else 0
            raise CampaignError(f"{where}: the base scenario has {n} {table[:-2]} "
                                f"(indices 0-{n - 1})", source)
        return [*arr, idx, name], table
    head, name = g[8], g[9]
    if name is None:
        if head not in _TOP_FACTORS:
            raise CampaignError(f"{where}: unknown factor (top-level: "
                                f"{', '.join(sorted(_TOP_FACTORS))}; or section.key)", source)
        return [head], ""
    if head not in FACTOR_KEYS or name not in FACTOR_KEYS[head]:
        known = FACTOR_KEYS.get(head)
        hint = (f"keys of {head}: {', '.join(sorted(known))}" if known else
                f"sections: {', '.join(k for k in FACTOR_KEYS if '[' not in k)}")
        raise CampaignError(f"{where}: unknown factor ({hint})", source)
    return [head, name], head


def _set(data: dict[str, Any], path: list[str | int], value: Any) -> None:
    node: Any = data
    for p in path[:-1]:
        if isinstance(p, str) and p not in node:
            node[p] = {}
        node = node[p]
    node[path[-1]] = value


def apply(base: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """The scenario data with the factor ``values`` set (keys as in the spec).

    The wind is given either as north/east or as from_deg/speed; a factor in one form turns
    the base's wind into that form first, so ``wind.speed`` varies a north/east wind too. A
    ``faults[i].duration_s`` sets that fault's ``until_s`` to its ``at_s`` plus it. Setting
    ``formation.template`` drops the base's formation file."""
    data = copy.deepcopy(base)
    wind = data.get("wind")
    keys = set(values)
    if isinstance(wind, dict):
        n, e = wind.get("north", 0.0), wind.get("east", 0.0)
        if keys & {"wind.from_deg", "wind.speed"} and ("north" in wind or "east" in wind) \
                and _is_number(n) and _is_number(e):
            wind.pop("north", None)
            wind.pop("east", None)
            wind["speed"] = math.hypot(n, e)
            wind["from_deg"] = math.degrees(math.atan2(-e, -n)) % 360.0
        frm, spd = wind.get("from_deg", 0.0), wind.get("speed", 0.0)
        if keys & {"wind.north", "wind.east"} and ("from_deg" in wind or "speed" in wind) \
                and _is_number(frm) and _is_number(spd):
            wind.pop("from_deg")
            wind.pop("speed")
            spd, frm = float(spd), math.radians(float(frm))
            wind["north"] = -spd * math.cos(frm)
            wind["east"] = -spd * math.sin(frm)
    if "formation.template" in values and isinstance(data.get("formation"), dict):
        data["formation"].pop("file", None)
    lengths: list[tuple[int, Any]] = []
    for key, v in values.items():
        m = re.fullmatch(r"faults\[(\d+)\]\.duration_s", key)
        if m:
            lengths.append((int(m.group(1)), v))
            continue
        _set(data, _split(key, base, "")[0], v)
    for i, length in lengths:
        fault = data["faults"][i]
        fault["until_s"] = fault.get("at_s", 0.0) + length
    return data


def _first_problem(exc: ScenarioError, source: str) -> str:
    line = str(exc).splitlines()[0]
    return line[len(source) + 2:] if line.startswith(source + ": ") else line


def _check_scenario(data: dict[str, Any], source: str) -> None:
    scn.parse_scenario(data, source)


def load_spec(path: str | Path) -> CampaignSpec:
    """Read and check a campaign spec: every key known, every distribution possible (each
    extreme accepted by the scenario's own checks, the other factors at their middle),
    before any run is drawn."""
    src = str(path)
    try:
        raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise CampaignError(f"cannot read: {exc.strerror}", src) from exc
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"TOML syntax error: {exc}", src) from exc
    for k in raw:
        if k not in ("campaign", "factors"):
            raise CampaignError(f"{k}: unknown key (the spec has [campaign] and [factors])",
                                src)
    camp = raw.get("campaign")
    if not isinstance(camp, dict):
        raise CampaignError("campaign: required table ([campaign] with scenario and runs)",
                            src)
    for k in camp:
        if k not in _CAMPAIGN:
            raise CampaignError(f"campaign.{k}: unknown key (keys: "
                                f"{', '.join(sorted(_CAMPAIGN))})", src)
    runs = camp.get("runs")
    if not isinstance(runs, int) or isinstance(runs, bool) or not 1 <= runs <= 1_000_000:
        raise CampaignError(f"campaign.runs: {runs!r} is not an integer in [1, 1000000]", src)
    seed = camp.get("seed", 1)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise CampaignError(f"campaign.seed: {seed!r} is not an integer", src)
    sname = camp.get("scenario")
    if not isinstance(sname, str):
        raise CampaignError("campaign.scenario: required (a shipped scenario name or a path)",
                            src)
    rel = Path(path).parent / sname
    try:
        spath = scn.resolve_scenario(rel if rel.is_file() else sname)
        base = tomllib.loads(spath.read_text(encoding="utf-8"))
    except (ScenarioError, tomllib.TOMLDecodeError) as exc:
        raise CampaignError(f"campaign.scenario: {exc}", src) from exc
    spath = spath.resolve()
    form = base.get("formation")
    if isinstance(form, dict) and isinstance(form.get("file"), str):
        form["file"] = str((spath.parent / form["file"]).resolve())
    base.pop("name", None)
    try:
        _check_scenario(base, str(spath))
    except ScenarioError as exc:
        raise CampaignError(f"campaign.scenario: {exc}", src) from exc
    table = raw.get("factors", {})
    if not isinstance(table, dict):
        raise CampaignError("factors: must be a table", src)
    factors = []
    for key, v in sorted(_flatten(table)):
        _split(key, base, src)
        factors.append((key, parse_distribution(v, key, src)))
    for key, dist in factors:
        if key == "seed" and not all(isinstance(x, int) and 0 <= x < MAX_SEED
                                     for x in dist.extremes()):
            raise CampaignError(f"factors.seed: {dist.describe()} leaves [0, {MAX_SEED}) "
                                "(JSBSim's seed range, with an aircraft's id)", src)
    middle = {k: d.middle() for k, d in factors}
    for key, dist in factors:
        for x in dist.extremes():
            try:
                _check_scenario(apply(base, {**middle, key: x}), src)
            except ScenarioError as exc:
                hint = "; clamp it with min/max" if dist.kind == "normal" else ""
                raise CampaignError(f"factors.{key}: {dist.describe()} reaches {x!r}, which "
                                    f"the scenario refuses ({_first_problem(exc, src)}){hint}",
                                    src) from None
    name = camp.get("name", Path(path).stem)
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
        raise CampaignError(f"campaign.name: {name!r} is not a name of letters, digits, "
                            "'_', '-' or '.'", src)
    return CampaignSpec(name, src, spath, base, runs, seed, tuple(factors))


def resolve_campaign(name_or_path: str | Path) -> Path:
    """A spec path, or the name of a shipped campaign (``weather_faults`` →
    hil/campaigns/weather_faults.toml); a missing one is left for :func:`load_spec` to
    report."""
    p = Path(name_or_path)
    shipped = CAMPAIGN_DIR / f"{name_or_path}.toml"
    return shipped if not p.is_file() and shipped.is_file() else p


def run_name(spec: CampaignSpec, index: int) -> str:
    """The name of run ``index`` (its directory and its scenario's name)."""
    return f"{spec.name}-{index:05d}"


def sample_run(spec: CampaignSpec, index: int) -> RunPlan:
    """Run ``index``: each factor drawn from its own generator seeded by the campaign seed,
    the run and the key; without a ``seed`` factor the flight's seed is drawn the same way.
    Raises :class:`CampaignError` if the factors together make an unflyable scenario."""
    values: dict[str, Any] = {}
    for key, dist in spec.factors:
        values[key] = dist.draw(random.Random(f"{spec.seed}/{index}/{key}"))
    if "seed" not in values:
        values["seed"] = random.Random(f"{spec.seed}/{index}/seed").randrange(1, MAX_SEED)
    data = apply(spec.base, values)
    name = run_name(spec, index)
    data = {"name": name, **data}
    try:
        _check_scenario(data, spec.source)
    except ScenarioError as exc:
        raise CampaignError(f"run {index}: the factors together give a scenario it refuses "
                            f"({_first_problem(exc, spec.source)}; drawn: "
                            f"{json.dumps(values, default=str)})", spec.source) from None
    return RunPlan(index, name, values, data)


__all__ = ["FACTOR_KEYS", "KINDS", "CampaignSpec", "Distribution", "RunPlan", "apply",
           "load_spec", "parse_distribution", "resolve_campaign", "run_name", "sample_run"]
