"""The experiment sets: the paper's (Figs. 10-16), the comparison with the baselines, and the
generalization suite, with the suite's verdict against its targets."""

from __future__ import annotations

import copy

from .scenarios import Scenario, scenario_from_mapping

__all__ = [
    "paper_scenarios",
    "compare_scenarios",
    "suite_scenarios",
    "suite_verdict",
    "CONTROLLER_VARIANTS",
    "SUITE_CASES",
    "real_sensor",
]


def paper_scenarios(quick: bool = False, base: dict | None = None) -> dict:
    """The paper's control experiments with our defaults: name -> :class:`Scenario`.

    ``nominal`` (2 kg throughout, Fig. 10); ``mass-3kg``, ``mass-4kg``, ``mass-1kg``: the mass
    changes from 2 kg at t = 60 s (three reference periods of 20 s) and the run goes on to
    200 s (Figs. 11-16); the same three with the identifier frozen (``*-frozen``), the baseline
    that shows what online learning buys. ``quick`` shortens everything for tests.
    """
    base = copy.deepcopy(base or {})
    if quick:
        base.setdefault("duration", 60.0)
        base.setdefault("reference", {}).setdefault("period", 10.0)
        base.setdefault("identifier", {}).setdefault("warm_generations", 30)
        base["identifier"].setdefault("window", 200)
        change = 20.0
    else:
        change = 60.0
    out = {"nominal": scenario_from_mapping(base, "nominal")}
    for mass in (3, 4, 1):
        d = copy.deepcopy(base)
        d["disturbance"] = [{"time": change, "mass": float(mass)}]
        out[f"mass-{mass}kg"] = scenario_from_mapping(d, f"mass-{mass}kg")
    for mass in (3, 4, 1):
        d = copy.deepcopy(base)
        d["disturbance"] = [{"time": change, "mass": float(mass)}]
        d.setdefault("identifier", {})["generations_per_sample"] = 0
        out[f"mass-{mass}kg-frozen"] = scenario_from_mapping(d, f"mass-{mass}kg-frozen")
    return out


CONTROLLER_VARIANTS = {
    "genfuzzy": {},
    "paper-preset": {"identifier": {"preset": "paper"}},
    "frozen": {"identifier": {"generations_per_sample": 0}},
    "pid": {"controller": "pid"},
    "exact-inverse": {"controller": "exact"},  # with genfuzzy's feedback term, if one is set
    "adaptive-physics": {"controller": "adaptive-physics"},
    "adaptive-linear": {"controller": "adaptive-linear"},
}


def compare_scenarios(quick: bool = False, base: dict | None = None, masses=(3.0, 4.0, 1.0)) -> dict:
    """Baselines through the same loop, scenarios and metrics: (mass, variant) -> Scenario.

    Variants: genfuzzy's default, the paper's exact configuration, the frozen identifier (no
    online learning), a PID controller tuned once at 2 kg, the exact-model inverse (equation
    1 with the true parameters at every sample: an upper bound for any inverse controller; with
    the same feedback term as genfuzzy's when ``base`` sets one, so the bound stays like for like),
    and the two adaptive inverses by recursive least squares (equation (1)'s basis, genfuzzy's
    rows), through the same sensor and feedback term.
    """
    out = {}
    for mass in masses:
        for variant, extra in CONTROLLER_VARIANTS.items():
            data = copy.deepcopy(base or {})
            if quick:
                data.setdefault("duration", 60.0)
                data.setdefault("reference", {}).setdefault("period", 10.0)
                data.setdefault("identifier", {}).setdefault("warm_generations", 30)
            change = 20.0 if quick else 60.0
            data["disturbance"] = [{"time": change, "mass": float(mass)}]
            for key, value in extra.items():
                if isinstance(value, dict):
                    data.setdefault(key, {}).update(value)
                else:
                    data[key] = value
            name = f"mass-{mass:g}kg-{variant}"
            out[(mass, variant)] = scenario_from_mapping(data, name)
    return out


#: The generalization suite: name -> scenario overrides, every case at the controller's defaults.
#: Masses 0.5-5 kg up and down (several changes in one run), friction halved and doubled, real
#: sensors (white noise, a quantizing encoder, a sample of delay), other reference shapes, another
#: sample time.
SUITE_CASES = {
    "mass-0.5kg": {"disturbance": [{"time": 60.0, "mass": 0.5}]},
    "mass-5kg": {"disturbance": [{"time": 60.0, "mass": 5.0}]},
    "mass-up-down": {
        "duration": 300.0,
        "disturbance": [
            {"time": 60.0, "mass": 4.0},
            {"time": 160.0, "mass": 1.5},
            {"time": 220.0, "mass": 3.0},
        ],
    },
    "friction-half": {"disturbance": [{"time": 60.0, "friction": 0.25}]},
    "friction-double": {"disturbance": [{"time": 60.0, "friction": 1.0}]},
    **{
        f"noise-{std:g}": {"noise_std": std, "disturbance": [{"time": 60.0, "mass": 3.0}]}
        for std in (0.001, 0.002, 0.005)
    },
    **{
        f"encoder-{counts}": {"encoder_counts": counts, "disturbance": [{"time": 60.0, "mass": 3.0}]}
        for counts in (1024, 4096)
    },
    "delay-1": {"measurement_delay": 1, "disturbance": [{"time": 60.0, "mass": 3.0}]},
    "sine": {"reference": {"shape": "sine"}, "disturbance": [{"time": 60.0, "mass": 3.0}]},
    "random-steps": {
        "reference": {"shape": "steps", "amplitude": 1.2, "step_time": 5.0},
        "disturbance": [{"time": 60.0, "mass": 3.0}],
    },
    "dt-0.02": {"dt": 0.02, "disturbance": [{"time": 60.0, "mass": 3.0}]},
}


def real_sensor(loop) -> bool:
    """Whether a loop's sensor is not ideal (noise, an encoder or a delay)."""
    return loop.noise_std > 0 or loop.encoder_counts > 0 or loop.measurement_delay > 0


def suite_scenarios(quick: bool = False, base: dict | None = None, cases=None) -> dict:
    """The generalization suite's scenarios (name -> Scenario); ``quick`` shortens them for tests."""
    out = {}
    for name, extra in SUITE_CASES.items():
        if cases is not None and name not in cases:
            continue
        data = copy.deepcopy(base or {})
        for key, value in copy.deepcopy(extra).items():
            if isinstance(value, dict):
                data.setdefault(key, {}).update(value)
            else:
                data[key] = value
        if quick:
            scale = 1.0 / 6.0
            data["duration"] = float(data.get("duration", 200.0)) * scale
            data.setdefault("reference", {})["period"] = 20.0 * scale
            if "step_time" in data["reference"]:
                data["reference"]["step_time"] *= scale
            data.setdefault("identifier", {}).setdefault("warm_generations", 10)
            data["identifier"].setdefault("window", 120)
            for d in data.get("disturbance", []):
                d["time"] *= scale
        out[name] = scenario_from_mapping(data, name)
    return out


def _late_periods(summary: dict, after: float, period: float, bound: dict | None = None) -> str:
    """The periods ending at or after ``after`` s whose RMSE is above twice the nominal one (the
    recovery threshold at :func:`genfuzzy.metrics.change_metrics`' defaults), as text: what kept
    the recovery time beyond ``after``. With ``bound`` (the exact-model inverse's summary of the
    same scenario), each period also gives the bound's RMSE over the same period."""
    nominal = summary.get("rmse_nominal")
    rows = summary.get("period_rmse") or []
    if nominal is None or not rows:
        return ""
    threshold = 2.0 * nominal
    bound_at = {round(start, 6): value for start, value in (bound or {}).get("period_rmse") or []}

    def one(start, value):
        text = f"{start:g}-{start + period:g} s at {value:.3g}"
        b = bound_at.get(round(start, 6))
        return text if b is None else f"{text} (exact inverse {b:.3g})"

    late = [
        one(start, value)
        for start, value in rows
        if start + period >= after - 1e-9 and not value <= threshold
    ]
    return f"{', '.join(late)} rad > 2 x nominal {threshold:.3g}" if late else ""


def suite_verdict(
    name: str, summary: dict, scenario: Scenario, periods: int = 3, bound: dict | None = None
) -> tuple[bool, str]:
    """Pass/fail against the suite's targets, with the measured reason.

    Target: the loop recovers (recovery time not null and at most ``periods`` reference periods)
    to a final RMSE of at most 0.03 rad on an ideal sensor; on a real one (:func:`real_sensor`)
    to at most 0.05 rad, from a nominal RMSE of at most 0.03 rad. ``bound``: the exact-model
    inverse's summary of the same case; a late recovery's periods then also give its RMSE over
    each of them (is the late period late for the ideal feedforward too?).
    """
    limit = 0.05 if real_sensor(scenario.loop) else 0.03
    period = scenario.loop.reference.period
    final = summary.get("rmse_final")
    rec = summary.get("recovery_time_s")
    if summary.get("status") != "complete":
        return False, f"run {summary.get('status')}: {summary.get('reason')}"
    if final is None:
        return False, "no full period to measure"
    reasons = []
    nominal = summary.get("rmse_nominal")
    if real_sensor(scenario.loop) and nominal is not None and nominal > 0.03:
        reasons.append(f"nominal RMSE {nominal:.3g} rad > 0.03 rad")
    if scenario.loop.disturbances:
        if rec is None:
            reasons.append("never recovered to 2 x rmse_nominal")
        elif rec > periods * period + 1e-9:
            why = f"recovery {rec:g} s > {periods} periods ({periods * period:g} s)"
            after = scenario.loop.disturbances[0].time + periods * period
            late = _late_periods(summary, after, period, bound)
            reasons.append(why + (f": {late}" if late else ""))
    if final > limit:
        reasons.append(f"final RMSE {final:.3g} rad > {limit} rad")
    return (not reasons), "; ".join(reasons) or "ok"
