"""The COMA-DIAL diagnostics of a set of run directories, one Markdown row per cell
(experiment, method, label), means over its seeds:

    python3 tools/coma_diagnostics.py results/ablations/simple-reference-coma

Columns: the final return (mean over the last 10 % of the evaluations, as `report` computes it,
then mean ± std over seeds), the evaluation's policy entropy (nats; ln 5 = 1.609 is uniform) at
iteration 100, 800 and at the end, the smallest greedy-action fraction at the end (a move the
greedy policy never takes is 0), the critic loss over the first ⌊T/2⌋ steps and over the rest
(first row and final 10 %), the mean actor learning rate over the first 500 iterations
(α_max = 0.001 there means the learning-rate scaling never slowed the actor), and the spread
max_u − min_u of the critic's counterfactual Q over an agent's actions (mean over the first 500
iterations and over the final 10 %; "—" in files of schema 4, which lack it).

Reads `metrics.csv` (schema 4: `train_critic_loss_early`, `train_critic_loss_late`,
`eval_policy_entropy`, `eval_greedy_actions`; schema 5: `train_q_spread`) and `config.toml`
(its `label`) of every
finished directory below the argument that has both. Standard library only.
"""
import csv
import math
import os
import re
import statistics
import sys


def runs(root):
    for d, _, files in os.walk(root):
        if "metrics.csv" in files and "config.toml" in files:
            yield d


def label_of(config_text):
    m = re.search(r'^label\s*=\s*"([^"]*)"', config_text, re.M)
    return m.group(1) if m else ""


def field(config_text, key):
    m = re.search(r"^%s\s*=\s*\"?([^\"\n]*)\"?" % key, config_text, re.M)
    return m.group(1) if m else "?"


def num(v):
    return float(v) if v not in ("", None) else math.nan


def at(rows, iteration, column):
    for r in rows:
        if int(r["iteration"]) >= iteration:
            return num(r.get(column))
    return math.nan


def summarize(d):
    with open(os.path.join(d, "config.toml")) as f:
        config = f.read()
    with open(os.path.join(d, "metrics.csv")) as f:
        rows = list(csv.DictReader(f))
    last = int(rows[-1]["iteration"])
    if last < int(field(config, "iterations")):
        return None
    final = [r for r in rows if int(r["iteration"]) >= 0.9 * last]
    mean = lambda xs: statistics.fmean(xs) if xs else math.nan
    greedy = rows[-1].get("eval_greedy_actions", "")
    fractions = [float(v) for role in greedy.split("|") if role for v in role.split(";")]
    return {
        "cell": (field(config, "experiment"), field(config, "method"), label_of(config)),
        "final": mean([num(r["eval_return_mean"]) for r in final]),
        "h100": at(rows, 100, "eval_policy_entropy"),
        "h800": at(rows, 800, "eval_policy_entropy"),
        "hend": num(rows[-1].get("eval_policy_entropy")),
        "min_greedy": min(fractions) if fractions else math.nan,
        "early0": num(rows[1].get("train_critic_loss_early")) if len(rows) > 1 else math.nan,
        "late0": num(rows[1].get("train_critic_loss_late")) if len(rows) > 1 else math.nan,
        "early": mean([num(r.get("train_critic_loss_early")) for r in final]),
        "late": mean([num(r.get("train_critic_loss_late")) for r in final]),
        "lr500": mean([num(r.get("actor_lr")) for r in rows[1:] if int(r["iteration"]) <= 500]),
        "spread500": mean(
            [num(r.get("train_q_spread")) for r in rows[1:] if int(r["iteration"]) <= 500]
        ),
        "spread": mean([num(r.get("train_q_spread")) for r in final]),
    }


def fmt(v, spec):
    return "—" if math.isnan(v) else format(v, spec)


def main():
    cells = {}
    for d in sorted(runs(sys.argv[1])):
        s = summarize(d)
        if s is None:
            continue  # unfinished
        cells.setdefault(s["cell"], []).append(s)
    print(
        "| experiment | method | change | seeds | final return | H(π) at 100 / 800 / end "
        "| min greedy fraction (end) | critic loss early / late, first row | "
        "critic loss early / late, final 10 % | mean α, iterations ≤ 500 | "
        "Q spread, iterations ≤ 500 / final 10 % |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for (experiment, method, label), ss in sorted(cells.items()):
        m = lambda k: statistics.fmean(s[k] for s in ss)
        finals = [s["final"] for s in ss]
        std = statistics.pstdev(finals) if len(finals) > 1 else 0.0
        print(
            f"| {experiment} | {method} | {label or 'preset'} | {len(ss)} "
            f"| {m('final'):.2f} ± {std:.2f} | {m('h100'):.2f} / {m('h800'):.2f} / "
            f"{m('hend'):.2f} | {m('min_greedy'):.3f} | {m('early0'):.3f} / {m('late0'):.3f} "
            f"| {m('early'):.3f} / {m('late'):.3f} | {m('lr500'):.2e} "
            f"| {fmt(m('spread500'), '.3f')} / {fmt(m('spread'), '.3f')} |"
        )


if __name__ == "__main__":
    main()
