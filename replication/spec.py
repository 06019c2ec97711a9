"""Replication specs: one TOML manifest per thesis table or figure (``replication/specs/*.toml``).

A spec names the tasks, the method variants, the seeds, the budget of each scale (``smoke`` for CI,
``quick`` for one CPU machine, ``paper`` for the thesis's own budget), the metrics, the thesis's claims
as checkable predicates (:mod:`goalbench.replication.claims`), the figures of the report and every
deviation from the thesis. Results the suite does not implement yet are listed in ``planned.toml``
and are reported as such, never faked.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

SCALES = ("smoke", "quick", "paper")


class SpecError(ValueError):
    pass


@dataclass(frozen=True)
class Variant:
    """One curve of a figure: a method with its config overrides."""

    key: str
    method: str
    label: str
    config: dict[str, Any] = field(default_factory=dict)
    # Spec task -> the task this variant runs and is evaluated on instead, reported under the spec task: the
    # state oracle of an image task runs on its state version (same evaluator cases, ground-truth metrics).
    runs_on: dict[str, str] = field(default_factory=dict)
    # Spec task -> this variant's settings on that task alone ([variants.task_config."<id>"]), merged last: HER's
    # indicator threshold is a distance in each task's own latent space.
    task_config: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass(frozen=True)
class Budget:
    """How long one run trains and how often it is evaluated and checkpointed (budget units)."""

    budget: int
    eval_every: int
    checkpoint_every: int


@dataclass(frozen=True)
class Scale:
    name: str
    budget: int
    eval_every: int
    checkpoint_every: int
    task_variant: str  # "full" or "smoke": which registered id of each task the scale runs on
    config: dict[str, Any] = field(default_factory=dict)  # overrides applied to every variant
    note: str = ""
    seeds: int | None = None  # the scale's default seed count, when it differs from the spec's
    # Per-task budgets where tasks of one result cost very different amounts ([scales.<name>.tasks."<id>"]).
    task_budgets: dict[str, Budget] = field(default_factory=dict)
    # Per-task settings of this scale (that table's ``config``), over the spec's per-task settings: Push and Reach's
    # batch of 2,048 shrunk to a smoke batch.
    task_config: dict[str, dict[str, Any]] = field(default_factory=dict)

    def budget_for(self, task: str) -> Budget:
        """The budget of ``task`` (its full id) at this scale: its own, else the scale's."""
        return self.task_budgets.get(task, Budget(self.budget, self.eval_every, self.checkpoint_every))


@dataclass(frozen=True)
class Spec:
    id: str
    title: str
    chapter: str
    source: str
    tasks: tuple[str, ...]
    seeds: int
    variants: tuple[Variant, ...]
    scales: dict[str, Scale]
    claims: tuple[dict[str, Any], ...]
    figures: tuple[dict[str, Any], ...]
    deviations: tuple[dict[str, str], ...]
    choices: tuple[dict[str, str], ...]
    budget_unit: str
    table_metrics: tuple[str, ...] = ()
    reference: str | None = None
    # Per-task method settings ([task_config."<id>"]), e.g. Table B.2's network sizes: deep-merged over the scale's
    # overrides and under each variant's own config, so a variant (an ablation) still has the last word.
    task_config: dict[str, dict[str, Any]] = field(default_factory=dict)
    # Per table metric, the factor the report's table multiplies it by to show it in the thesis's units
    # (Table 2.1's normalised distances ×100); other metrics are shown as stored.
    table_scale: dict[str, float] = field(default_factory=dict)

    def default_seeds(self, scale: str) -> int:
        return self.scales[scale].seeds or self.seeds

    def task_for(self, task: str, scale: str, variant: str | None = None) -> str:
        """The registered id a run of ``task`` uses at ``scale``: the variant's ``runs_on`` task if it names one,
        and the smoke version at smoke scale."""
        for candidate in self.variants:
            if candidate.key == variant:
                task = candidate.runs_on.get(task, task)
        if self.scales[scale].task_variant == "full":
            return task
        name, version = task.rsplit("-", 1)
        return f"{name}-smoke-{version}"

    def variant(self, key: str) -> Variant:
        for variant in self.variants:
            if variant.key == key:
                return variant
        raise SpecError(f"{self.id} has no variant {key!r}; variants: {[v.key for v in self.variants]}")


@dataclass(frozen=True)
class PlannedResult:
    id: str
    title: str
    chapter: str
    issue: str
    # Real-robot results: why simulation cannot reproduce them, and the implemented result closest to them.
    not_reproducible: str = ""
    counterpart: str = ""


def _read(name: str) -> dict[str, Any]:
    text = resources.files("goalbench.replication.specs").joinpath(name).read_text()
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise SpecError(f"specs/{name}: {error}") from error


# What a spec takes from the spec whose runs it reads (``runs_from``) and must not redefine.
INHERITED_KEYS = ("tasks", "seeds", "budget_unit", "task_config")


def _inherit_runs(data: dict[str, Any], name: str) -> dict[str, Any]:
    """A spec with ``runs_from = { spec = "fig-2.4", variants = [...], tasks = [...] }`` reports on (some of)
    another spec's runs: the thesis draws Table 2.1 and Figs B.1, B.3 and B.4 from the runs behind Fig 2.4.
    It takes that spec's seeds, per-task settings and scales, the named variants (default: all) and tasks
    (default: all), so those runs are the same ones (the same run ids) and are trained once. It may add
    variants of its own (Table 2.1's ablations), which run on the same tasks and settings; with scales of its
    own (Table B.1's budgets) it inherits no variants, since different budgets are different runs."""
    source = data["runs_from"]
    redefined = [key for key in INHERITED_KEYS if key in data]
    if redefined:
        raise SpecError(
            f"specs/{name}: takes its runs from {source.get('spec')!r} and must not also define {redefined}"
        )
    base = _read(f"{source['spec']}.toml")
    if "runs_from" in base:  # Fig B.1 reads Table 2.1's runs, which are partly Fig 2.4's
        base = _inherit_runs(base, f"{source['spec']}.toml")
    known = {v["key"]: v for v in base["variants"]}
    wanted = source.get("variants", [] if "scales" in data else list(known))
    unknown = [key for key in wanted if key not in known]
    if unknown:
        raise SpecError(
            f"specs/{name}: runs_from variants {unknown} are not in {source['spec']!r}; its variants: {list(known)}"
        )
    if wanted and "scales" in data:
        raise SpecError(
            f"specs/{name}: defines its own scales, so its runs differ from {source['spec']!r}'s and it "
            "cannot share that spec's variants; drop runs_from.variants or the scales"
        )
    inherited = {key: base[key] for key in INHERITED_KEYS if key in base}
    scales = data.get("scales", base["scales"])
    if "tasks" in source:  # a subset of the tasks, with their own settings only
        unknown = [task for task in source["tasks"] if task not in base["tasks"]]
        if unknown:
            raise SpecError(
                f"specs/{name}: runs_from tasks {unknown} are not in {source['spec']!r}; its tasks: {base['tasks']}"
            )
        keep = lambda settings: {task: value for task, value in settings.items() if task in source["tasks"]}
        inherited["tasks"] = list(source["tasks"])
        inherited["task_config"] = keep(base.get("task_config", {}))
        scales = {scale: {**settings, "tasks": keep(settings.get("tasks", {}))} for scale, settings in scales.items()}
        known = {
            key: {**v, **{part: keep(v[part]) for part in ("runs_on", "task_config") if part in v}}
            for key, v in known.items()
        }
    # The choices and deviations behind the runs are the base spec's; the spec's own come first.
    notes = {key: [*data.get(key, []), *base.get(key, [])] for key in ("choices", "deviations")}
    return {
        **data,
        **inherited,
        "scales": scales,
        "variants": [*(known[key] for key in wanted), *data.get("variants", [])],
        **notes,
    }


def _parse(data: dict[str, Any], name: str) -> Spec:
    if "runs_from" in data:
        data = _inherit_runs(data, name)
    try:
        variants = tuple(
            Variant(
                key=v["key"],
                method=v["method"],
                label=v.get("label", v["key"]),
                config=dict(v.get("config", {})),
                runs_on=dict(v.get("runs_on", {})),
                task_config={task: dict(c) for task, c in v.get("task_config", {}).items()},
            )
            for v in data["variants"]
        )
        scales = {
            scale: Scale(
                name=scale,
                budget=int(s["budget"]),
                eval_every=int(s["eval_every"]),
                checkpoint_every=int(s.get("checkpoint_every", s["eval_every"])),
                task_variant=s.get("task_variant", "full"),
                config=dict(s.get("config", {})),
                note=s.get("note", ""),
                seeds=s.get("seeds"),
                task_budgets={
                    task: Budget(
                        int(b["budget"]), int(b["eval_every"]), int(b.get("checkpoint_every", b["eval_every"]))
                    )
                    for task, b in s.get("tasks", {}).items()
                    if "budget" in b or "eval_every" in b
                },
                task_config={task: dict(b["config"]) for task, b in s.get("tasks", {}).items() if "config" in b},
            )
            for scale, s in data["scales"].items()
        }
        spec = Spec(
            id=data["id"],
            title=data["title"],
            chapter=data["chapter"],
            source=data["source"],
            tasks=tuple(data["tasks"]),
            seeds=int(data["seeds"]),
            variants=variants,
            scales=scales,
            claims=tuple(_expand_claims(data.get("claims", []), tuple(data["tasks"]), name)),
            figures=tuple(data.get("figures", [])),
            deviations=tuple(data.get("deviations", [])),
            choices=tuple(data.get("choices", [])),
            budget_unit=data["budget_unit"],
            table_metrics=tuple(data.get("table_metrics", [])),
            reference=data.get("reference"),
            task_config={task: dict(c) for task, c in data.get("task_config", {}).items()},
            table_scale={metric: float(factor) for metric, factor in data.get("table_scale", {}).items()},
        )
    except KeyError as error:
        raise SpecError(f"specs/{name}: missing field {error}") from error
    _check_claims(spec, name)
    for figure in spec.figures:
        if figure.get("kind") not in FIGURE_KINDS:
            raise SpecError(
                f"specs/{name}: figure {figure.get('title', '?')!r} has kind {figure.get('kind')!r}; "
                f"kinds: {list(FIGURE_KINDS)}"
            )
        if figure.get("band", "std") not in CURVE_BANDS:
            raise SpecError(
                f"specs/{name}: figure {figure.get('title', '?')!r} has band {figure.get('band')!r}; "
                f"bands: {list(CURVE_BANDS)}"
            )
    for variant in spec.variants:
        for what, tasks in (("runs_on", variant.runs_on), ("task_config", variant.task_config)):
            stray = sorted(set(tasks) - set(spec.tasks))
            if stray:
                raise SpecError(
                    f"specs/{name}: variant {variant.key!r} {what} names tasks {stray} that the spec does not "
                    f"run; its tasks: {list(spec.tasks)}"
                )
    missing = [s for s in SCALES if s not in spec.scales]
    if missing:
        raise SpecError(f"specs/{name}: scales {missing} missing; every spec defines {list(SCALES)}")
    per_scale = [set(s.task_budgets) | set(s.task_config) for s in spec.scales.values()]
    unknown = sorted(set(spec.task_config).union(*per_scale) - set(spec.tasks))
    if unknown:
        raise SpecError(
            f"specs/{name}: settings for tasks {unknown} that the spec does not run; its tasks: {list(spec.tasks)}"
        )
    for scale in spec.scales.values():
        own = Budget(scale.budget, scale.eval_every, scale.checkpoint_every)
        for where, budget in [("", own), *((f" task {t}", b) for t, b in scale.task_budgets.items())]:
            if budget.eval_every <= 0 or budget.budget <= 0 or budget.budget % budget.eval_every:
                raise SpecError(
                    f"specs/{name}: scale {scale.name}{where}: budget must be a positive multiple of eval_every"
                )
            if budget.checkpoint_every % budget.eval_every:
                raise SpecError(
                    f"specs/{name}: scale {scale.name}{where}: checkpoint_every must be a multiple of eval_every"
                )
    return spec


# curve: a metric over training; trace: a stored per-step array; heatmaps: stored 2-D arrays; strips: stored
# evaluation images (goal, reconstruction, rollout frames: Fig 3.2); goal_grid: stored proposed goals (Figs 3.9, C.8).
FIGURE_KINDS = ("curve", "trace", "heatmaps", "strips", "goal_grid", "paths")
# A curve's band over seeds, as the thesis draws it: one standard deviation (ddof 1; Chapters 2 and 3.2) or the
# 95% t-interval of the mean (RIG's figures: "each plot shows a 95% confidence interval of the mean").
CURVE_BANDS = ("std", "ci95")


CHECK_KINDS = ("threshold", "comparison", "increase")
COMBINE_MODES = ("all", "any")
# The forms of a tolerance's ``learned`` condition; see claims.py.
LEARNED_FORMS = ("below_start", "above_start", "threshold", "check")


def expand_learned(check: dict[str, Any]) -> dict[str, Any]:
    """The check behind a tolerance's ``learned`` condition. Its operand defaults to the tolerance's operand ``a``
    (variant, metric, task, spec); ``variant``, ``metric`` and ``task`` may name another (an object's distance for
    a manipulation claim, the contrasting method of a "prior methods fail" claim). Forms:
    ``{ below_start = f }``: the final value below f times the run's own start value, per seed;
    ``{ above_start = d }``: the final value above the start value by d, per seed;
    ``{ op = ">=" | "<=", value = v }``: a threshold on the final value;
    ``{ kind = "increase" | "threshold", ... }``: a whole check (the contrast a "prior methods fail" claim draws:
    the same measure rising for the method the thesis says succeeds)."""
    learned = check["learned"]
    operand = {key: value for key, value in check["a"].items() if key in ("variant", "metric", "task", "spec")}
    operand.update({key: learned[key] for key in ("variant", "metric", "task") if key in learned})
    if "kind" in learned:
        return {**operand, **learned}
    if "below_start" in learned:
        return {
            "kind": "comparison",
            "better": "lower",
            "a": {**operand, "at": "final"},
            "b": {**operand, "at": "start", "times": float(learned["below_start"])},
        }
    if "above_start" in learned:
        return {"kind": "increase", **operand, "from": "start", "to": "final", "margin": float(learned["above_start"])}
    return {"kind": "threshold", **operand, "at": "final", "op": learned["op"], "value": float(learned["value"])}


def _learned_form(learned: Any) -> str | None:
    if not isinstance(learned, dict):
        return None
    forms = [form for form in ("below_start", "above_start") if form in learned]
    if "kind" in learned:
        forms.append("check" if learned["kind"] in ("increase", "threshold") else "unknown")
    elif {"op", "value"} <= set(learned) and learned["op"] in (">=", "<="):
        forms.append("threshold")
    return forms[0] if len(forms) == 1 else None


def expand_check(check: dict[str, Any], spec_tasks: tuple[str, ...], where: str) -> list[dict[str, Any]]:
    """One written check -> the checks it stands for, so that "A vs each of B, C, D on each task" is one entry.
    ``versus = ["her", "uvd"]``: a comparison of ``a`` with each listed variant in turn; its ``b`` defaults to ``a``'s
    operand (an explicit ``b`` table, without a variant, overrides keys of it). ``tasks = [...]`` or ``"all"`` (the
    spec's tasks, in order): the check on each task, every operand's ``task`` set to it. Both: tasks outer, rivals
    inner, the order in which a reader would write them out."""
    check = dict(check)
    versus = check.pop("versus", None)
    tasks = check.pop("tasks", None)
    if versus is not None:
        if check.get("kind") != "comparison":
            raise SpecError(f"{where}: versus belongs to comparisons, not to a check of kind {check.get('kind')!r}")
        if not (isinstance(versus, list) and versus and all(isinstance(v, str) for v in versus)):
            raise SpecError(f"{where}: versus must be a non-empty list of variant keys, got {versus!r}")
        if len(set(versus)) != len(versus):
            raise SpecError(f"{where}: versus names a variant twice: {versus}")
        if "variant" in check.get("b", {}):
            raise SpecError(f"{where}: with versus, b names no variant (versus lists them); got {check['b']!r}")
        if not isinstance(check.get("a"), dict):
            raise SpecError(f"{where}: a comparison with versus needs its a operand")
    if tasks is not None:
        if tasks == "all":
            tasks = list(spec_tasks)
        if not (isinstance(tasks, list) and tasks and all(isinstance(t, str) for t in tasks)):
            raise SpecError(f'{where}: tasks must be "all" or a non-empty list of task ids, got {tasks!r}')
        if len(set(tasks)) != len(tasks):
            raise SpecError(f"{where}: tasks names a task twice: {tasks}")
        given = [key for key in ("a", "b") if "task" in check.get(key, {})] + (["the check"] if "task" in check else [])
        if given:
            raise SpecError(f"{where}: with tasks, no operand names its own task; {given} does")
    rivals = [{**check, "b": {**check["a"], **check.get("b", {}), "variant": rival}} for rival in versus or []]
    expanded = []
    for task in tasks or [None]:
        for one in rivals or [check]:
            if task is not None:
                one = {**one, **{key: {**one[key], "task": task} for key in ("a", "b") if key in one}}
                if "a" not in one:  # threshold and increase checks name their operand inline
                    one["task"] = task
            expanded.append(one)
    return expanded


def _expand_claims(claims: list[dict[str, Any]], spec_tasks: tuple[str, ...], name: str) -> list[dict[str, Any]]:
    expanded = []
    for claim in claims:
        where = f"specs/{name}: claim {claim.get('id', '?')}"
        checks = [one for check in claim.get("checks", []) for one in expand_check(check, spec_tasks, where)]
        expanded.append({**claim, "checks": checks} if "checks" in claim else dict(claim))
    return expanded


def _check_claims(spec: Spec, name: str) -> None:
    """Every claim operand names a variant and task of its spec (or of the other spec it names); every check has a
    known kind; every tolerance says how it knows that its method learned (a tie at failure is no result)."""
    variants = {variant.key for variant in spec.variants}
    for claim in spec.claims:
        where = f"specs/{name}: claim {claim['id']}"
        if claim.get("combine", "all") not in COMBINE_MODES:
            raise SpecError(f"{where} has combine = {claim['combine']!r}; valid: {list(COMBINE_MODES)}")
        for check in claim.get("checks", []):
            if check.get("kind") not in CHECK_KINDS:
                raise SpecError(f"{where} has a check of kind {check.get('kind')!r}; valid kinds: {list(CHECK_KINDS)}")
            checks = [check]
            if check["kind"] == "comparison" and float(check.get("margin", 0.0)) < 0:
                if _learned_form(check.get("learned")) is None:
                    raise SpecError(
                        f"{where}: a tolerance (margin {check.get('margin')}) passes when every method fails alike, so "
                        f"it needs learned = {{ below_start = f }}, {{ above_start = d }}, {{ op, value }} or a whole "
                        f"increase or threshold check (forms {list(LEARNED_FORMS)}); got {check.get('learned')!r}"
                    )
                checks.append(expand_learned(check))
            elif "learned" in check:
                raise SpecError(f"{where}: learned belongs to tolerances (comparisons with a negative margin)")
            for operand in (o for c in checks for o in ([c[k] for k in ("a", "b") if k in c] or [c])):
                if "spec" in operand:
                    continue  # checked when the claim is evaluated, once every spec is loaded
                if operand.get("variant") not in variants:
                    raise SpecError(f"{where} names variant {operand.get('variant')!r}; variants: {sorted(variants)}")
                if "task" in operand and operand["task"] not in spec.tasks:
                    raise SpecError(f"{where} names task {operand['task']!r}; tasks: {list(spec.tasks)}")


def load_specs() -> dict[str, Spec]:
    """Every implemented spec, by id."""
    folder = resources.files("goalbench.replication.specs")
    specs = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".toml") and entry.name != "planned.toml":
            spec = _parse(_read(entry.name), entry.name)
            specs[spec.id] = spec
    return specs


def load_planned() -> dict[str, PlannedResult]:
    """Thesis results listed but not implemented yet, by id."""
    data = _read("planned.toml")
    return {
        p["id"]: PlannedResult(
            id=p["id"],
            title=p["title"],
            chapter=p["chapter"],
            issue=p.get("issue", ""),
            not_reproducible=p.get("not_reproducible", ""),
            counterpart=p.get("counterpart", ""),
        )
        for p in data["planned"]
    }


def _thesis_order(result_id: str) -> list[object]:
    """fig-3.2 before fig-3.11: numbers compare as numbers."""
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", result_id)]


def chapters(specs: dict[str, Spec], planned: dict[str, PlannedResult]) -> dict[str, list[str]]:
    """Chapter name -> result ids (implemented and planned), in the thesis's order."""
    grouped: dict[str, list[str]] = {}
    for result in [*specs.values(), *planned.values()]:
        grouped.setdefault(result.chapter, []).append(result.id)
    return {chapter: sorted(ids, key=_thesis_order) for chapter, ids in sorted(grouped.items())}
