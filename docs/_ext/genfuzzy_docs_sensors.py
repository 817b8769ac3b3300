"""Generated results pages: genfuzzy on real sensors, genfuzzy compare over seeds (with the
adaptive baselines) and the identification peers (see ``genfuzzy_docs``)."""

from __future__ import annotations

from genfuzzy_docs import VARIANT_LABELS, load, med_worst, num, provenance, seconds, table


def _runs_row(label: str, runs: list[dict], passing: int) -> list[str]:
    def mw(key, fmt=num):
        return med_worst([r.get(key) for r in runs], fmt)

    return [
        label,
        f"{passing} of {len(runs)}",
        mw("rmse_nominal"),
        mw("rmse_after_change"),
        mw("rmse_final"),
        mw("recovery_time_s", seconds),
    ]


def sensors_page() -> str:
    suite = load("sensors/summary.json")
    rows = []
    for case, c in suite["cases"].items():
        runs = [s for name, s in suite["scenarios"].items() if name.split("@")[0] == case]
        rows.append(_runs_row(f"{case}, 2 -> 3 kg", runs, c["passing"]))
    masses = load("sensors/masses.json")
    for case in dict.fromkeys(r["case"] for r in masses["runs"]):
        for mass in (4.0, 1.0):
            runs = [r for r in masses["runs"] if r["case"] == case and r["mass"] == mass]
            rows.append(_runs_row(f"{case}, 2 -> {mass:g} kg", runs, sum(r["passes"] for r in runs)))
    reasons = [f"- **{case}**: {c['reasons']}" for case, c in suite["cases"].items() if c["reasons"]]
    reasons += [
        f"- **{r['case']}, 2 -> {r['mass']:g} kg**, seed {r['seed']}: {r['reason']}"
        for r in masses["runs"]
        if not r["passes"]
    ]
    found = [
        f"{name.split('@')[0]}: {num(s['warm_start']['sensor_noise']['noise_estimate'], 2)} rad -> "
        f"{num(s['warm_start']['sensor_noise']['measurement_filter'], 2)} rad/s"
        for name, s in suite["scenarios"].items()
        if name.endswith("@seed0") and "sensor_noise" in s.get("warm_start", {})
    ]
    return "\n".join(
        [
            provenance("sensors"),
            "",
            provenance("sensors-masses", masses),
            "",
            "Every case at the defaults, only the sensor changed; 200 s, the mass changes at 60 s, "
            "RMSE in rad per 20 s period, median / worst over the seeds. A run passes with a nominal "
            "RMSE of at most 0.03 rad, a recovery within 3 periods (60 s) and a final RMSE of at most "
            "0.05 rad.",
            "",
            table(
                ["case", "passing", "nominal", "after change", "final", "recovery (s)"],
                rows,
            ),
            "",
            "The noise each run found and the filter it chose (seed 0): " + "; ".join(found) + ".",
            "",
            "The runs that miss a target, with the measured reason:" if reasons else "Every run passes.",
            "",
            *reasons,
        ]
    )


def peers_page() -> str:
    peers = load("identification/peers.json")
    labels = {
        "genfuzzy-default": f"genfuzzy default, {peers['settings']['generations']} generations",
        "genfuzzy-paper": f"the paper's configuration, {peers['settings']['paper_generations']} generations",
        "linear-lstsq": "linear least squares (affine in the rows)",
        "physics-lstsq": "least squares on equation (1)'s basis (structure known)",
        "mlp": f"scikit-learn MLP {peers['settings']['mlp_width']} x {peers['settings']['mlp_width']}",
        "anfis": f"xanfis ANFIS, {peers['settings']['anfis_rules']} rules",
    }
    rows = [
        [
            labels.get(m, m),
            num(t["validation_nrmse_median"]),
            num(t["validation_nrmse_worst"]),
            num(t["fit_seconds_median"]),
        ]
        for m, t in peers["table"].items()
    ]
    return "\n".join(
        [
            provenance("identification-peers", peers),
            "",
            f"The same training and validation rows per seed (seeds {peers['seeds'][0]}-{peers['seeds'][-1]}): "
            "genfuzzy's excitation data in the default regressor's rows (the paper's configuration on its "
            "own rows of the same data); validation NRMSE on the fresh realization.",
            "",
            table(["model", "validation NRMSE median", "worst", "fit (s, median)"], rows),
        ]
    )


def compare_seeds_page() -> str:
    data = load("compare-seeds/summary.json")
    rows = []
    for mass in ("3kg", "4kg", "1kg"):
        for variant, label in VARIANT_LABELS.items():
            t = data["table"].get(f"mass-{mass}-{variant}")
            if t is None:
                continue

            def mw(key, fmt=num, t=t):
                return f"{fmt(t[key]['median'])} / {fmt(t[key]['worst'])}"

            rows.append(
                [
                    f"2 -> {mass[:-2]} kg",
                    label,
                    f"{t['passing']} of {len(t['seeds'])}",
                    mw("rmse_nominal"),
                    mw("rmse_after_change"),
                    mw("rmse_final"),
                    mw("recovery_time_s", seconds),
                ]
            )
    return "\n".join(
        [
            provenance("compare-seeds", data),
            "",
            "Median / worst over the seeds; passing: recovered within 3 periods (60 s) to a final RMSE of "
            "at most 0.03 rad.",
            "",
            table(
                ["change", "controller", "passing", "nominal", "after change", "final", "recovery (s)"],
                rows,
            ),
        ]
    )
