"""REPORT.md's study across seeds: the verdicts on the paper's claims and the learners' statistics."""

from __future__ import annotations

from ...core import config as _config
from ..seeds import LEARNER_NAMES
from .format import _BARS, _f, _fin, _pct, _table


ALPHA = _BARS.num("protocols.bars.significance")  # significance level of the McNemar statements



METRIC_LABELS = {"success_rate": "success (%)", "arrival_time_mean_s": "arrival time (s)",
                 "cost_of_transport_jpm_mean": "cost of transport (J/m)", "biomimetic_rate": "biomimetic episodes (%)"}



def _iqm_cell(iqm, ci, per_seed, pct: bool) -> str:
    fmt = (lambda v: _pct(v)) if pct else (lambda v: _f(v, 2))
    seeds = ", ".join("–" if v is None or not _fin(v) else fmt(v) for v in per_seed)
    return f"**{fmt(iqm)}** [{fmt(ci[0])}, {fmt(ci[1])}] ({seeds})"



def claims_section(R: dict) -> list[str]:
    """The paper's claims about the CPG, each with this project's figure across seeds and a verdict
    (``evaluation.verdicts``: the data in reports/verdicts.json)."""
    V = R.get("verdicts")
    if not V or not V["claims"]:
        return []
    studies = V["studies"]
    seeds = sorted({n for st in studies.values() for n in st["learners"].values()})
    md = ["## The paper's claims about the CPG, judged across seeds", "",
          "Each claim as the paper makes it, measured on the seeds studies (`robofish seeds`: every seed's policy of "
          "a learner, trained with its `scripts/train_all.sh` line and `--seed k`, on one protocol; "
          f"{' or '.join(str(n) for n in seeds)} seeds per learner, the files in `reports/seed-policies/`). Cells: the "
          "interquartile mean across seeds [95 % stratified-bootstrap CI] (every seed's value), and rliable's "
          "probability that a seed of the first learner improves on a seed of the second, with its CI. Verdict: "
          "*supported* when that CI lies wholly on the claimed side of one half, *reversed* when wholly on the other, "
          "*not supported* when it contains one half (no difference shown at 95 %). The data: `reports/verdicts.json`.",
          "", "Studied: " + "; ".join(f"`{p}`: " + ", ".join(LEARNER_NAMES.get(n, n) for n in st["learners"])
                                      for p, st in studies.items()) + ".", ""]
    for c in V["claims"]:
        md += [f"### {c['claim']}", ""]
        rows = []
        for r in c["rows"]:
            pct = r["metric"] in ("success_rate", "biomimetic_rate")
            a = f"{LEARNER_NAMES.get(r['a'], r['a'])}: " + _iqm_cell(r["a_iqm"], r["a_ci"], r["a_seeds"], pct)
            if "b" in r:
                b = f"{LEARNER_NAMES.get(r['b'], r['b'])}: " + _iqm_cell(r["b_iqm"], r["b_ci"], r["b_seeds"], pct)
                lo, hi = r["probability_ci"]
                p = f"{_f(r['probability'], 2)} [{_f(lo, 2)}, {_f(hi, 2)}]"
            else:
                b, p = "–", "–"
            if "difference_s" in r:
                lo, hi = r["difference_ci"]
                p += f"; IQM difference {_f(r['difference_s'], 2)} s [{_f(lo, 2)}, {_f(hi, 2)}]"
            rows.append([f"`{r['protocol']}`", METRIC_LABELS.get(r["metric"], r["metric"]), a, b, p,
                         f"**{r['verdict']}**"])
        md += [_table(["protocol", "figure", "claimed better", "against", "P(improvement) [CI]", "verdict"], rows), ""]
    if V["missing"]:
        md += ["Not judged for want of a seeds study (protocol: learners): " + "; ".join(V["missing"]) + ".", ""]
    return md



def seeds_section(R: dict, cfg: _config.Config | None = None) -> list[str]:
    """Five (or K) seeds per learner: IQM and stratified-bootstrap CI next to the shipped policy's number."""
    S = R.get("seeds")
    if not S:
        return []
    shipped = R.get("target_seed0", {}) if S["protocol"] == "target" and S["protocol_seed"] == 0 else {}
    rows = []
    for algo, L in S["learners"].items():
        name = LEARNER_NAMES.get(algo, algo)
        sh = shipped.get(name, {})
        cells = [name, str(L["seeds"])]
        for key, d in (("success_rate", 3), ("arrival_time_mean_s", 2), ("path_stretch_mean", 3)):
            m = L[key]
            per = ", ".join(_f(v, d) for v in m["per_seed"])
            cells.append(f"**{_f(m['iqm'], d)}** [{_f(m['ci'][0], d)}, {_f(m['ci'][1], d)}] ({per}); shipped "
                         f"{_f(sh.get(key), d)}")
        rows.append(cells)
    return [f"## Seeds: every learner trained with {max(L['seeds'] for L in S['learners'].values())} seeds "
            f"({S['protocol']}, protocol seed {S['protocol_seed']}, {S['episodes']} episodes)", "",
            "A shipped policy is one draw of its learner. Per learner: the interquartile mean across seeds (rliable's "
            f"IQM), its 95 % stratified-bootstrap CI ({format(S['resamples'], ',').replace(',', ' ')} resamples) and "
            "every seed's value (seed order), then the shipped policy's value (`robofish seeds`, "
            "`reports/seeds.json`; per seed, arrival and stretch are means over that seed's successful episodes).", "",
            *_seeds_model_note(S, cfg),
            _table(["learner", "seeds", "success rate", "arrival time (s)", "path stretch"], rows), ""]



def _seeds_model_note(S: dict, cfg: _config.Config | None) -> list[str]:
    """A warning when the seeds study was evaluated on another servo model than today's."""
    today = int((cfg if cfg is not None else _config.default())["fish.joint_actuator.envelope"])
    was = S.get("servo_envelope")
    if was == today:
        return []
    then = ("an older servo model (the study predates the torque-limited servo and does not record its model: "
            "the speed envelope or none)" if was is None else f"`fish.joint_actuator.envelope: {was}`")
    return [f"**Not today's model.** These seeds were trained and evaluated on {then}; today's model is "
            f"`envelope: {today}`. Their figures are not comparable with the rest of this report until the "
            "study is rerun.", ""]
