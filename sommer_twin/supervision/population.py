"""A population of machines around a scenario's model, supervised to a set of targets on Dask.

A supervisor is given the model; every machine it meets differs from it.  A population
(``sommer-twin evaluate --population N --spread 20%``) draws N plants around each
scenario's model -- the drive's k_m and R, the damping c, the unbalance e, the shaft's
k_zeta and its material damping lambda, those the structure has and the model does not set
to zero -- each factor uniform within +- ``spread`` of the model's value (uniform, not
log-uniform: the spread is a tolerance band, symmetric in the value), from one seeded
generator per scenario.  Each (plant, target) is one point of a sweep
(:func:`~sommer_twin.sweep.run_sweep`: serial, a ``LocalCluster`` or any Dask scheduler,
streamed to Parquet, resumable, with its progress line): the ROS-free supervised loop
(:func:`~.harness.run_supervised`, the twin's timing) with 1 % additive sensor noise, given
the model, run on the plant, judged by :func:`~.evaluation.control_verdict` on the plant's
record and the plant's own analysis (:func:`~.verdicts.free_speeds`) -- never the model's,
never the supervisor's word.

The report (:func:`report`, :func:`plot_population`) sets reached, refused and failed
against what each plant's analysis says is reachable: per scenario, target and
expectation, the fractions the goal asks for -- every reachable target reached, no false
``reached``, no rotor left captured, every unreachable target held at its nearest free
speed -- and the plants that fall short, with why.  Speeds rad/s, times s, energy J.
"""
from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..physics.parameter_set import ParameterError
from ..simulation.scenario import build_scenario, load_scenario
from ..sweep.spec import SweepPoint
from .sensors import SensorSettings

__all__ = ["PopulationSpec", "PopulationGroup", "PARAMETERS", "DEFAULT_TARGETS", "DEFAULT_DURATIONS", "QUANTITY",
           "parse_spread", "parse_group", "summarize_population", "report", "plot_population", "run_population",
           "PASSING"]

#: the sweep quantity of a population's rows
QUANTITY = "supervision"

#: what a population varies: short name -> (dotted key by structure model, what it is)
PARAMETERS = {
    "k_m": ({"jeffcott_shaft": "drive.torque_constant", "lateral_rotor": "drive.torque_constant"},
            "the motor's torque constant, N·m/A"),
    "R": ({"jeffcott_shaft": "drive.resistance", "lateral_rotor": "drive.resistance"},
          "the armature resistance, ohm"),
    "c": ({"jeffcott_shaft": "structure.external_damping", "lateral_rotor": "structure.disc_damping"},
          "the external damping, N·s/m (the lateral rotor's disc damping R_e)"),
    "e": ({"lateral_rotor": "structure.eccentricity"}, "the disc's eccentricity, m"),
    "k_zeta": ({"jeffcott_shaft": "structure.stiffness_zeta"}, "the shaft's stiffer bending stiffness, N/m"),
    "lambda": ({"jeffcott_shaft": "structure.material_damping"}, "the material damping, s"),
}

#: rad/s per scenario: targets the model holds and ones it does not, near each zone's edges
DEFAULT_TARGETS = {"second_kind": (130.0, 150.0), "first_kind_lateral": (60.0, 80.0),
                   "third_kind_c100": (140.0, 160.0)}
#: s of simulated time per run (the control rows' durations: Section 3's drive time constant is 9.6 s)
DEFAULT_DURATIONS = {"second_kind": 60.0, "first_kind_lateral": 150.0, "third_kind_c100": 40.0}

#: the verdicts that pass
PASSING = ("reached", "held at its nearest free speed")


def parse_spread(text) -> float:
    """``"20%"`` or ``"0.2"`` -> 0.2 (a fraction in (0, 1))."""
    raw = str(text).strip()
    try:
        value = float(raw[:-1]) / 100.0 if raw.endswith("%") else float(raw)
    except ValueError:
        raise ParameterError(f"--spread must be a fraction or a percentage (20%), got {text!r}") from None
    if not (0.0 < value < 1.0):
        raise ParameterError(f"--spread must be in (0, 100 %), got {text!r}")
    return value


def parse_group(text) -> tuple[str, tuple | None]:
    """``NAME`` or ``NAME=T1,T2,...`` (targets rad/s) -> (name, targets or None)."""
    name, _, targets = str(text).partition("=")
    name = name.strip()
    if not name:
        raise ParameterError(f"--population-scenario expects NAME or NAME=T1,T2 (rad/s), got {text!r}")
    if not targets:
        return name, None
    try:
        values = tuple(float(x) for x in targets.split(","))
    except ValueError:
        raise ParameterError(f"--population-scenario {name}: targets must be numbers, got {targets!r}") from None
    if not values or any(not (math.isfinite(v) and v > 0) for v in values):
        raise ParameterError(f"--population-scenario {name}: targets must be speeds > 0 rad/s, got {targets!r}")
    return name, values


@dataclass(frozen=True)
class PopulationGroup:
    """One scenario's share of a population: its model's values, the drawn plants, the targets.

    Attributes
    ----------
    name : str
        The scenario as given (a name in ``config/`` or a path).
    values : dict
        The model's flat dotted-key values (a worker needs no file).
    source : str
        Where they came from (for messages).
    targets : tuple of float
        rad/s.
    duration : float
        s of simulated time per run.
    parameters : tuple of str
        The names of :data:`PARAMETERS` drawn for this scenario.
    draws : tuple of tuple of float
        One row per plant: each parameter's factor (plant value / model value).
    """

    name: str
    values: dict
    source: str
    targets: tuple
    duration: float
    parameters: tuple
    draws: tuple

    def model(self):
        return build_scenario(dict(self.values), self.source)

    def plant_set(self, member: int) -> list[str]:
        """``KEY=VALUE`` of plant ``member``: the model's value of each drawn key times its factor."""
        model = self.values["structure.model"]
        out = []
        for name, factor in zip(self.parameters, self.draws[member]):
            key = PARAMETERS[name][0][model]
            out.append(f"{key}={float(self.values[key]) * factor!r}")
        return out

    def to_dict(self) -> dict:
        return {"scenario": self.name, "targets_rad_s": list(self.targets), "duration_s": self.duration,
                "parameters": list(self.parameters), "draws": [list(d) for d in self.draws],
                "scenario_values": self.values}


def _group(name: str, targets, n: int, spread: float, rng, duration: float | None = None) -> PopulationGroup:
    model = load_scenario(name)
    kind = model.values.get("structure.model")
    varied = []
    for p, (keys, _) in PARAMETERS.items():
        key = keys.get(kind)
        if key is None or (key.startswith("drive.") and model.drive is None):
            continue  # the structure has no such parameter, or a torque source drives it
        if float(model.values.get(key, 0.0)) != 0.0:  # a spread of nothing is nothing (Section 5's lambda)
            varied.append(p)
    if not varied:
        raise ParameterError(f"--population-scenario {name}: a population varies {', '.join(PARAMETERS)} of a "
                             f"Jeffcott shaft or a lateral rotor; {model.name} is a {kind} (its zones are no "
                             f"analysis' but transient observations)")
    if targets is None:
        if model.name not in DEFAULT_TARGETS:
            raise ParameterError(f"--population-scenario {name}: give its targets, {name}=T1,T2 (rad/s)")
        targets = DEFAULT_TARGETS[model.name]
    for t in targets:
        if t > model.rated_speed:
            raise ParameterError(f"--population-scenario {name}: target {t:g} rad/s is above the machine's rated "
                                 f"speed {model.rated_speed:g} rad/s")
    draws = tuple(tuple(float(x) for x in rng.uniform(1.0 - spread, 1.0 + spread, len(varied))) for _ in range(n))
    dur = float(duration if duration is not None else DEFAULT_DURATIONS.get(model.name, 60.0))
    return PopulationGroup(name, dict(model.values), model.source, tuple(float(t) for t in targets), dur,
                           tuple(varied), draws)


#: the key columns of a population's rows: which point a row is (the factors: plant / model)
_FACTOR = {p: f"{p}_factor" for p in PARAMETERS}


@dataclass(frozen=True)
class PopulationSpec:
    """A population of plants around scenarios' models, each supervised to each target: a
    study the sweep runner runs, stores and resumes (see :mod:`sommer_twin.sweep.tasks`).

    Build with :meth:`create`.  A point is (scenario, plant, target); its row holds the
    plant's factors, the supervisor's word and the verdict on the plant's record.
    """

    groups: tuple
    n: int
    spread: float
    seed: int
    noise: float = 0.01
    quantity: str = QUANTITY
    exchange_rate_hz: float = 1000.0
    _layout: tuple = field(default=(), repr=False, compare=False)

    @classmethod
    def create(cls, scenarios=None, n: int = 20, spread=0.2, seed: int = 0, noise: float = 0.01,
               durations: dict | None = None) -> "PopulationSpec":
        """``scenarios``: names, or (name, targets) pairs, or ``NAME=T1,T2`` strings (default
        Sections 3, 5 and 6 at c = 100 with :data:`DEFAULT_TARGETS`); ``n`` plants each,
        factors uniform in [1 - ``spread``, 1 + ``spread``] (a fraction, or "20%") from
        ``numpy.random.default_rng([seed, i])`` for the i-th scenario."""
        if int(n) != n or n < 1:
            raise ParameterError(f"--population must be an integer >= 1, got {n!r}")
        spread = parse_spread(spread) if isinstance(spread, str) else float(spread)
        if not (0.0 < spread < 1.0):
            raise ParameterError(f"--spread must be in (0, 1), got {spread!r}")
        if not (math.isfinite(noise) and 0.0 <= noise < 0.5):
            raise ParameterError(f"sensor noise must be in [0, 0.5), got {noise!r}")
        items = []
        for s in (scenarios or tuple(DEFAULT_TARGETS)):
            items.append(parse_group(s) if isinstance(s, str) else (s[0], tuple(s[1]) if s[1] else None))
        names = [x[0] for x in items]
        for x in names:
            if names.count(x) > 1:
                raise ParameterError(f"--population-scenario {x} given more than once")
        groups = tuple(_group(name, targets, int(n), spread, np.random.default_rng([int(seed), i]),
                              (durations or {}).get(name))
                       for i, (name, targets) in enumerate(items))
        layout = tuple((g, m, j) for g, grp in enumerate(groups) for m in range(int(n))
                       for j in range(len(grp.targets)))
        return cls(groups, int(n), spread, int(seed), float(noise), _layout=layout)

    # -- the sweep's view ------------------------------------------------------------------
    @property
    def n_points(self) -> int:
        return len(self._layout)

    def points(self) -> list[SweepPoint]:
        return [SweepPoint(i, ()) for i in range(self.n_points)]

    def locate(self, point) -> tuple:
        """(group, member, target rad/s) of a point (or its index)."""
        g, m, j = self._layout[point if isinstance(point, int) else point.index]
        grp = self.groups[g]
        return grp, m, grp.targets[j]

    @property
    def keys(self) -> tuple:
        return ("scenario", "member", "target_rad_s") + tuple(_FACTOR.values())

    def key_columns(self) -> list:
        import pyarrow as pa

        return [("scenario", pa.string()), ("member", pa.int64()), ("target_rad_s", pa.float64())] + [
            (c, pa.float64()) for c in _FACTOR.values()]

    def point_overrides(self, point) -> dict:
        grp, m, target = self.locate(point)
        out = {"scenario": grp.name, "member": m, "target_rad_s": target}
        out.update({c: None for c in _FACTOR.values()})
        out.update({_FACTOR[p]: f for p, f in zip(grp.parameters, grp.draws[m])})
        return out

    def figure_columns(self) -> list:
        import pyarrow as pa

        return [("plant_set", pa.list_(pa.string())), ("supervisor_outcome", pa.string()), ("reason", pa.string()),
                ("category", pa.string()), ("reachable", pa.bool_()), ("model_reachable", pa.bool_()),
                ("why", pa.string()), ("nearest_free_rad_s", pa.float64()),
                ("final_mean_speed_rad_s", pa.float64()), ("final_whirl", pa.float64()), ("free", pa.bool_()),
                ("captured", pa.bool_()), ("settle_time_s", pa.float64()), ("attempts", pa.int64()),
                ("energy_j", pa.float64())]

    def to_dict(self) -> dict:
        return {"quantity": self.quantity, "scenario": ", ".join(g.name for g in self.groups), "n": self.n,
                "spread": self.spread, "seed": self.seed, "distribution": "uniform", "noise": self.noise,
                "noise_model": "additive", "exchange_rate_hz": self.exchange_rate_hz,
                "groups": [g.to_dict() for g in self.groups]}

    @property
    def digest(self) -> str:
        """sha256 of everything that decides the results (the draws and the models' values)."""
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True, default=repr).encode()).hexdigest()

    def sensors(self, member: int) -> SensorSettings:
        """1 % additive noise (the twin's ``_noise`` configuration), seeded per plant."""
        return SensorSettings(noise=self.noise, seed=1 + int(member))

    def compute(self, point) -> dict:
        """Supervise the point's plant to its target and judge it on the plant's record."""
        from .evaluation import control_verdict
        from .harness import run_supervised
        from .verdicts import free_speeds

        grp, m, target = self.locate(point)
        model = grp.model()
        plant_set = grp.plant_set(m)
        plant = model.replace(plant_set)
        run = run_supervised(model, target, grp.duration, plant=plant, sensors=self.sensors(m),
                             exchange_rate_hz=self.exchange_rate_hz)
        verdict, _ = control_verdict(plant, target, run)
        state, free = verdict.state, verdict.free

        def finite(x):
            return float(x) if x is not None and math.isfinite(x) else None

        return {"outcome": "passed" if verdict.passed else "not passed", "plant_set": plant_set,
                "supervisor_outcome": run.outcome, "reason": run.reason, "category": verdict.category,
                "reachable": verdict.reachable, "model_reachable": free_speeds(model, target).reachable,
                "why": free.why, "nearest_free_rad_s": finite(free.nearest),
                "final_mean_speed_rad_s": finite(state.mean_speed), "final_whirl": finite(state.whirl),
                "free": state.free, "captured": state.captured, "settle_time_s": verdict.settle_time,
                "attempts": int(run.attempts), "energy_j": finite(run.energy_j),
                "error": "the plant's integration diverged" if run.diverged else None}

    def point_cost_s(self, point) -> float:
        """s a point takes, from a 2 s supervised slice of each scenario's first plant; also
        fills the disk caches the workers then load (kernels, the model's zones and plan
        tables)."""
        from .harness import run_supervised

        cost = 0.0
        for grp in self.groups:
            model = grp.model()
            start = time.perf_counter()
            run_supervised(model, grp.targets[0], 2.0, plant=model.replace(grp.plant_set(0)),
                           sensors=self.sensors(0), exchange_rate_hz=self.exchange_rate_hz)
            cost = max(cost, (time.perf_counter() - start) * grp.duration / 2.0)
        return cost

    def plot(self, path, table):
        return plot_population(path, table, self)


# -- the report ------------------------------------------------------------------------------
def _rows(table) -> list[dict]:
    return table.to_pylist() if hasattr(table, "to_pylist") else list(table)


def summarize_population(table) -> dict:
    """The goal's fractions per scenario, as measured: reachable targets reached, false
    ``reached`` (the supervisor's claim, not the plant's verdict), rotors left captured, unreachable targets held at their nearest free speed
    (counts and fractions; rows whose run failed are counted apart)."""
    out = {}
    for r in _rows(table):
        s = out.setdefault(r["scenario"], {"runs": 0, "errors": 0, "reachable": 0, "reached": 0, "unreachable": 0,
                                           "held_at_nearest": 0, "false_reached": 0, "left_captured": 0,
                                           "model_wrong": 0, "passed": 0})
        s["runs"] += 1
        if r["category"] is None:
            s["errors"] += 1
            continue
        s["passed"] += r["outcome"] == "passed"
        # a claim of `reached` the plant's record does not bear out, whatever else the verdict
        # says of it (a rotor held at the target but captured there is left captured too)
        s["false_reached"] += r["supervisor_outcome"] == "reached" and r["category"] != "reached"
        s["left_captured"] += r["category"] == "left captured"
        s["model_wrong"] += bool(r["model_reachable"]) != bool(r["reachable"])
        if r["reachable"]:
            s["reachable"] += 1
            s["reached"] += r["category"] == "reached"
        else:
            s["unreachable"] += 1
            s["held_at_nearest"] += r["category"] == "held at its nearest free speed"
    for s in out.values():
        s["reached_fraction"] = s["reached"] / s["reachable"] if s["reachable"] else None
        s["held_fraction"] = s["held_at_nearest"] / s["unreachable"] if s["unreachable"] else None
        judged = s["runs"] - s["errors"]
        s["passed_fraction"] = s["passed"] / judged if judged else None
    return out


def _frac(a, b) -> str:
    return f"{a}/{b} ({100.0 * a / b:.0f} %)" if b else "-"


def report(table, spec: PopulationSpec | None = None) -> str:
    """The population as Markdown: one line per scenario, target and expectation (what the
    plant's own analysis says), the goal's fractions per scenario, and every plant that
    falls short with its factors, its verdict and the supervisor's reason."""
    rows = _rows(table)
    cats = ("reached", "held at its nearest free speed", "false reached", "left captured", "missed",
            "refused a reachable target", "failed a reachable target", "not refused",
            "held away from its nearest free speed")
    lines = []
    if spec is not None:
        lines += [f"Population: {spec.n} plants per scenario, factors uniform within +-{100 * spec.spread:g} % of "
                  f"the model (seed {spec.seed}), {100 * spec.noise:g} % additive sensor noise, the twin's timing.",
                  ""]
    lines += ["| scenario | target [rad/s] | the plant's analysis | runs | supervisor: reached / refused / failed / "
              "unfinished | verdict | passed |", "|---|---|---|---|---|---|---|"]
    keyed = {}
    for r in rows:
        expectation = "run failed" if r["reachable"] is None else "reachable" if r["reachable"] else "unreachable"
        keyed.setdefault((r["scenario"], r["target_rad_s"], expectation), []).append(r)
    order = {"reachable": 0, "unreachable": 1, "run failed": 2}
    for (sc, target, expectation), rs in sorted(keyed.items(), key=lambda kv: (kv[0][0], kv[0][1], order[kv[0][2]])):
        words = [sum(r["supervisor_outcome"] == w for r in rs) for w in ("reached", "refused", "failed", "unfinished")]
        counts = {c: sum(r["category"] == c for r in rs) for c in cats}
        verdict = ", ".join(f"{n} {c}" for c, n in counts.items() if n)
        passed = sum(r["outcome"] == "passed" for r in rs)
        lines.append(f"| {sc} | {target:g} | {expectation} | {len(rs)} | "
                     f"{' / '.join(str(w) for w in words)} | {verdict or '-'} | {_frac(passed, len(rs))} |")
    lines += ["", "| scenario | reachable targets reached | false reached | rotors left captured | unreachable "
              "targets held at their nearest free speed | the model's expectation wrong | runs that failed |",
              "|---|---|---|---|---|---|---|"]
    for sc, s in summarize_population(rows).items():
        lines.append(f"| {sc} | {_frac(s['reached'], s['reachable'])} | {s['false_reached']} | {s['left_captured']} | "
                     f"{_frac(s['held_at_nearest'], s['unreachable'])} | {s['model_wrong']} | {s['errors']} |")
    short = [r for r in rows if r["outcome"] != "passed"]
    if short:
        lines += ["", "Short of the goal:", "", "| scenario | plant | target | factors | expected | plant | verdict | "
                  "supervisor |", "|---|---|---|---|---|---|---|---|"]
        for r in sorted(short, key=lambda r: (r["scenario"], r["target_rad_s"], r["member"])):
            factors = ", ".join(f"{p} {r[c]:.3f}" for p, c in _FACTOR.items() if r.get(c) is not None)
            expected = ("reachable" if r["reachable"] else f"unreachable ({r['why']}; nearest free "
                        f"{_num(r['nearest_free_rad_s'])} rad/s)")
            plant = (f"{_num(r['final_mean_speed_rad_s'])} rad/s" + ("" if r["free"] else " NOT free")
                     if r["category"] is not None else f"run failed: {r['error']}")
            word = (f"{r['supervisor_outcome']}: {(r['reason'] or '').replace('|', '/')}"
                    if r["supervisor_outcome"] else "-")
            if r["reachable"] is None:
                expected = "-"
            lines.append(f"| {r['scenario']} | {r['member']} | {r['target_rad_s']:g} | {factors} | {expected} | "
                         f"{plant} | {r['category'] or r['outcome']} | {word} |")
    return "\n".join(lines)


def _num(x, digits=2) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


_COLOURS = {"reached": "#2ca02c", "held at its nearest free speed": "#1f77b4", "false reached": "#d62728",
            "left captured": "#9467bd", "held away from its nearest free speed": "#ff7f0e", "missed": "#8c564b",
            "refused a reachable target": "#e377c2", "failed a reachable target": "#bcbd22", "not refused": "#17becf",
            None: "#000000"}


def telling_parameters(rows, parameters) -> tuple:
    """The two drawn parameters that best tell a scenario's outcomes apart: the largest
    |rank correlation| of each factor with the plant's analysis (reachable or not) plus
    that with the verdict (passed or not); the drawn order breaks ties."""
    def rank(x):
        x = np.asarray(x, float)
        return np.argsort(np.argsort(x)).astype(float)

    def corr(a, b):
        a, b = rank(a), rank(b)
        a, b = a - a.mean(), b - b.mean()
        den = math.sqrt(float(a @ a) * float(b @ b))
        return abs(float(a @ b)) / den if den > 0 else 0.0

    reach = [float(bool(r["reachable"])) for r in rows]
    passed = [float(r["outcome"] == "passed") for r in rows]
    score = {p: corr([r[_FACTOR[p]] for r in rows], reach) + corr([r[_FACTOR[p]] for r in rows], passed)
             for p in parameters}
    best = sorted(parameters, key=lambda p: (-score[p], list(parameters).index(p)))
    return tuple(best[:2]) if len(best) >= 2 else (best[0], best[0])


def plot_population(path, table, spec: PopulationSpec | None = None):
    """One panel per scenario and target: each plant at its two most telling factors
    (:func:`telling_parameters`), coloured by its verdict, a circle where the plant's
    analysis says the target is reachable and a triangle where it is not."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    rows = [r for r in _rows(table)]
    if not rows:
        return None
    panels = sorted({(r["scenario"], r["target_rad_s"]) for r in rows})
    cols = min(2, len(panels))
    nrows = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(5.2 * cols, 4.2 * nrows), squeeze=False)
    seen = set()
    for ax, (sc, target) in zip(axes.flat, panels):
        mine = [r for r in rows if (r["scenario"], r["target_rad_s"]) == (sc, target)]
        params = [p for p in _FACTOR if any(r[_FACTOR[p]] is not None for r in mine)]
        every = [r for r in rows if r["scenario"] == sc]
        px, py = telling_parameters(every, params)
        for r in mine:
            cat = r["category"]
            seen.add(cat)
            ax.scatter(r[_FACTOR[px]], r[_FACTOR[py]], s=46, color=_COLOURS.get(cat, "#7f7f7f"),
                       marker="o" if r["reachable"] else "^", edgecolor="k", linewidth=0.4, zorder=3)
        n_pass = sum(r["outcome"] == "passed" for r in mine)
        ax.set_title(f"{sc}, {target:g} rad/s: {n_pass}/{len(mine)} pass", fontsize=10)
        ax.set_xlabel(f"{px} (plant / model)")
        ax.set_ylabel(f"{py} (plant / model)")
        if spec is not None:  # the whole band drawn from, so panels compare
            lim = (1.0 - 1.05 * spec.spread, 1.0 + 1.05 * spec.spread)
            ax.set_xlim(*lim)
            ax.set_ylim(*lim)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    handles = [Line2D([], [], marker="s", ls="", color=_COLOURS.get(c, "#7f7f7f"), label=c or "run failed")
               for c in _COLOURS if c in seen]
    handles += [Line2D([], [], marker="o", ls="", color="0.5", label="reachable (the plant's analysis)"),
                Line2D([], [], marker="^", ls="", color="0.5", label="unreachable")]
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=8, frameon=False)
    title = "supervised population" + (f": +-{100 * spec.spread:g} %, {spec.n} plants per scenario" if spec else "")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.06 + 0.02 * math.ceil(len(handles) / 3), 1, 0.96))
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_population(spec: PopulationSpec, out_dir, scheduler: str | None = None, workers: int | None = None,
                   resume: bool = False, progress: bool = True, stream=None, client=None):
    """Run ``spec`` through the sweep runner (:func:`~sommer_twin.sweep.run_sweep`: serial
    for ``workers=0``, an embedded LocalCluster, or ``scheduler``), then write
    ``DIR/population.md`` (:func:`report`).  Returns (the sweep's run, the results table or
    None when interrupted)."""
    from ..sweep import read_results, run_sweep

    run = run_sweep(spec, out_dir, scheduler=scheduler, workers=workers, resume=resume, progress=progress,
                    stream=stream, client=client)
    if run.interrupted:
        return run, None
    table = read_results(out_dir)
    (Path(out_dir) / "population.md").write_text(report(table, spec) + "\n")
    return run, table
