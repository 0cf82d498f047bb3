#!/usr/bin/env python3
"""Regenerates results/baselines/: the paper's proposed law against classical ILC laws.

    cargo build --release && python3 scripts/baselines.py      # about 10 minutes on 2 cores

Options: --bin PATH (default target/release/ilcsweep), --out DIR (default results/baselines),
--work DIR (the sweeps and runs it makes; default a temporary folder, deleted afterwards).
Python's standard library only. Every number it writes comes from ilcsweep's own outputs
(the tuning sweeps' best.json and summary.csv, the evaluation runs' trials.csv), read back and
combined here without random numbers, so a rerun writes byte-identical files. REPORT.md says
how each law was tuned, what every figure rests on, and the verdicts.
"""

import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

# The evaluation: the paper's arm, trajectory, horizon (10 s), control period (1 ms), initial
# states (unit-uniform) and 10 trials; seed 1 for the evaluation, seed 101 for tuning (the
# chosen gains are never scored on the draws they were chosen on).
EVAL_ARMS = 1024
TUNE_ARMS = 128
EVAL_SEED = 1
TUNE_SEED = 101
TRIALS = 10
EARLY = 3  # "faster": the error after two learning updates
OBJECTIVE = "p95-rms"  # the tuning objective: p95 over arms of the worse joint's RMS error

SETTINGS = [
    (
        "a",
        "the paper's setting: x(0) redrawn in every trial",
        [],
    ),
    (
        "b",
        "identical initial conditions: each arm's x(0) drawn once",
        ["init.redraw=once"],
    ),
    (
        "c",
        "(b) plus 20% plant mismatch and a sinusoidal disturbance that varies between trials",
        [
            "init.redraw=once",
            "plant.mismatch=0.2",
            "plant.disturbance.amplitude=2",
            "plant.disturbance.omega=3",
            "plant.disturbance.amplitude_sd=0.5",
            "plant.disturbance.phase_sd=0.5",
            "plant.disturbance.rho=0.5",
        ],
    ),
]

# (name, law.kind, the tuned key, its seven values, what the key is, further settings). The
# classical laws keep the paper's current-trial feedback Γ = 200 (ilc.feedback = true) and tune
# their learning gain; the proposed law's learning gain is Γ itself (eq. 13 stores the feedback
# command), so it tunes Γ. It runs under both readings of the pulse (docs/model.md §3 k): as
# printed (`sampled`, the paper's literal reading and the default) and `averaged`. Seven values
# each, spanning the default, within the monotone range where `validate` gives one (β below
# 2/‖G‖² ≈ 8.65e4 for gradient ILC).
LAWS = [
    ("proposed", "current", "gamma", ["6.25", "12.5", "25", "50", "100", "200", "400"], "Γp = Γd (both joints)", []),
    (
        "proposed-averaged",
        "current",
        "gamma",
        ["6.25", "12.5", "25", "50", "100", "200", "400"],
        "Γp = Γd (both joints)",
        ["law.pulse=averaged"],
    ),
    ("pd", "pd", "ilc.ld", ["1.5", "3", "6", "12", "25", "50", "100"], "Ld (lead difference gain; Lp = 100)", []),
    (
        "gradient",
        "gradient",
        "ilc.gradient_step",
        ["1e4", "2e4", "3e4", "4e4", "6e4", "8e4", "8.6e4"],
        "β (gradient step)",
        [],
    ),
    (
        "norm-optimal",
        "norm-optimal",
        "ilc.rho",
        ["1e-10", "1e-9", "1e-8", "1e-7", "1e-6", "1e-5", "1e-4"],
        "ρ (weight of the change; w = 1)",
        [],
    ),
]
PROPOSED = ["proposed", "proposed-averaged"]


def ilcsweep(bin_, args):
    cmd = [bin_] + args
    r = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        sys.exit(f"baselines: `{' '.join(cmd)}` exited {r.returncode}:\n{r.stderr}")
    return r.stdout


def sets(items):
    out = []
    for s in items:
        out += ["--set", s]
    return out


def num(s):
    if s == "" or s is None:
        return None
    if s == "inf":
        return math.inf
    return float(s)


def quantile(xs, p):
    """Linear interpolation between order statistics (rank p·(n − 1)), as ilcsweep's."""
    xs = sorted(xs)
    if not xs:
        return None
    r = p * (len(xs) - 1)
    lo = math.floor(r)
    hi = min(lo + 1, len(xs) - 1)
    if xs[lo] == xs[hi]:
        return xs[lo]
    if math.isinf(xs[hi]):
        return xs[hi] if r > lo else xs[lo]
    return xs[lo] + (r - lo) * (xs[hi] - xs[lo])


def wilson(k, n, z=1.959963984540054):
    if n == 0:
        return (None, None)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def median_ci(xs):
    """The distribution-free 95% interval of a median: order statistics (k, n + 1 − k) with the
    largest k whose binomial coverage, 1 − 2·P(Bin(n, 1/2) < k), is at least 95% (exact, in
    integers)."""
    xs = sorted(xs)
    n = len(xs)
    total, cum, k = 2**n, 0, 0
    # cum = Σ_{i<k+1} C(n, i): raise k while 2·P(X ≤ k) ≤ 0.05.
    while k + 1 <= n // 2:
        cum += math.comb(n, k)
        if 40 * cum > total:
            break
        k += 1
    if k == 0:
        return (None, None)
    return (xs[k - 1], xs[n - k])


def read_trials(path):
    """Per arm, per trial: the worse joint's RMS error (rad; +∞ once diverged) and t* (s)."""
    arms = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            a, j = int(row["arm"]), int(row["trial"])
            if row["diverged"] == "1":
                rms, tt = math.inf, math.inf
            else:
                rms = max(float(row["rms1"]), float(row["rms2"]))
                tt = num(row["t_track"])
            arms.setdefault(a, {})[j] = (rms, tt)
    return arms


def fmt(x, digits=3):
    if x is None:
        return "–"
    if math.isinf(x):
        return "∞"
    if x == 0:
        return "0"
    if abs(x) >= 1e4 or abs(x) < 1e-3:
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}g}"


def tune(bin_, work, setting, law):
    sname, _, extra = setting
    name, kind, key, values, _, more = law
    d = os.path.join(work, f"tune-{sname}-{name}")
    ilcsweep(
        bin_,
        ["sweep", "--grid", f"{key}={','.join(values)}"]
        + sets([f"law.kind={kind}"] + more + extra)
        + [
            "--arms-per-point", str(TUNE_ARMS), "--trials", str(TRIALS), "--seed", str(TUNE_SEED),
            "--objective", OBJECTIVE, "--backend", "cpu", "--quiet", "--out", d,
        ],
    )
    with open(os.path.join(d, "best.json")) as f:
        best = json.load(f)
    chosen_point = best["best"]["point"]
    rows = []
    with open(os.path.join(d, "summary.csv"), newline="") as f:
        for r in csv.DictReader(f):
            if int(r["trial"]) != TRIALS:
                continue
            p = int(r["point"])
            obj = max(num(r["rms1_p95"]), num(r["rms2_p95"]))
            rows.append((p, point_value(d, p), obj, num(r["diverged_fraction"])))
    return point_value(d, chosen_point), rows


def point_value(d, point):
    """The tuned key's value at a point, as points.csv writes it."""
    with open(os.path.join(d, "points.csv"), newline="") as f:
        for r in csv.DictReader(f):
            if int(r["point"]) == point:
                return [v for k, v in r.items() if k not in ("point", "rho_eq16", "rho_u_model")][0]
    sys.exit(f"baselines: {d}/points.csv has no point {point}")


def evaluate(bin_, work, setting, law, value):
    sname, _, extra = setting
    name, kind, key, _, _, more = law
    d = os.path.join(work, f"eval-{sname}-{name}")
    ilcsweep(
        bin_,
        ["run"]
        + sets([f"law.kind={kind}", f"{key}={value}"] + more + extra)
        + [
            "--arms", str(EVAL_ARMS), "--trials", str(TRIALS), "--seed", str(EVAL_SEED),
            "--backend", "cpu", "--quiet", "--out", d,
        ],
    )
    return read_trials(os.path.join(d, "trials.csv"))


def per_trial(arms):
    rows = []
    n = len(arms)
    for j in range(1, TRIALS + 1):
        rms = [arms[a][j][0] for a in sorted(arms)]
        tt = [arms[a][j][1] for a in sorted(arms)]
        k = sum(1 for x in rms if math.isinf(x))
        lo, hi = wilson(k, n)
        rows.append(
            {
                "trial": j,
                "arms": n,
                "diverged": k,
                "diverged_fraction": k / n,
                "diverged_lo95": lo,
                "diverged_hi95": hi,
                "rms_p5": quantile(rms, 0.05),
                "rms_p50": quantile(rms, 0.5),
                "rms_p95": quantile(rms, 0.95),
                "t_track_p50": quantile(tt, 0.5),
            }
        )
    return rows


def paired(prop, base, trial):
    """Proposed against a baseline at one trial, arm by arm (the same draws: common random
    numbers): the share of arms where the proposed law's error is lower (ties: half each) with
    its Wilson interval, and the median of the ratio proposed/baseline with its
    distribution-free 95% interval (arms where both diverged are left out of the ratio; a
    diverged arm's error is +∞)."""
    wins, ratios = 0.0, []
    arms = sorted(prop)
    for a in arms:
        p, b = prop[a][trial][0], base[a][trial][0]
        if p < b:
            wins += 1
        elif p == b:
            wins += 0.5
        if math.isinf(p) and math.isinf(b):
            continue
        ratios.append(math.inf if math.isinf(p) else 0.0 if math.isinf(b) else p / b if b > 0 else math.inf)
    n = len(arms)
    lo, hi = wilson(wins, n)
    rlo, rhi = median_ci(ratios)
    return {
        "share_better": wins / n,
        "share_lo95": lo,
        "share_hi95": hi,
        "ratio_p50": quantile(ratios, 0.5),
        "ratio_lo95": rlo,
        "ratio_hi95": rhi,
        "ratio_arms": len(ratios),
    }


def verdict_of(c):
    if c["ratio_hi95"] is not None and c["ratio_hi95"] < 1:
        return "yes"
    if c["ratio_lo95"] is not None and c["ratio_lo95"] > 1:
        return "no"
    return "not shown"


def robust_verdict(prop, base):
    """More robust: fewer arms diverged (Wilson intervals apart), or, with none apart, a lower
    p95 of the final error over every arm."""
    p, b = prop[-1], base[-1]
    if p["diverged_hi95"] < b["diverged_lo95"]:
        return "yes (fewer diverged)"
    if p["diverged_lo95"] > b["diverged_hi95"]:
        return "no (more diverged)"
    if p["rms_p95"] < b["rms_p95"]:
        return "yes (lower p95)"
    if p["rms_p95"] > b["rms_p95"]:
        return "no (higher p95)"
    return "not shown"


def write_csv(path, header, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        for r in rows:
            w.writerow(["" if x is None else ("inf" if isinstance(x, float) and math.isinf(x) else x) for x in r])


def svg_figure(path, title, series):
    """Median over arms of the worse joint's RMS error per trial (log scale), with the 5th–95th
    percentile band, one line per law."""
    W, H, L, R, T, B = 640, 400, 70, 150, 40, 50
    colours = ["#d62728", "#ff7f0e", "#1f77b4", "#2ca02c", "#9467bd"]
    vals = [
        v
        for _, rows in series
        for r in rows
        for v in (r["rms_p5"], r["rms_p95"], r["rms_p50"])
        if v is not None and not math.isinf(v) and v > 0
    ]
    lo = 10 ** math.floor(math.log10(min(vals)))
    hi = 10 ** math.ceil(math.log10(max(vals)))

    def x(j):
        return L + (j - 1) / (TRIALS - 1) * (W - L - R)

    def y(v):
        v = min(max(v, lo), hi)
        return T + (math.log10(hi) - math.log10(v)) / (math.log10(hi) - math.log10(lo)) * (H - T - B)

    out = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
        f'<rect width="{W}" height="{H}" fill="white"/>',
        f'<text x="{W / 2:.1f}" y="20" text-anchor="middle" font-size="14">{title}</text>',
        f'<line x1="{L}" y1="{H - B}" x2="{W - R}" y2="{H - B}" stroke="black"/>',
        f'<line x1="{L}" y1="{T}" x2="{L}" y2="{H - B}" stroke="black"/>',
    ]
    e = math.log10(lo)
    while e <= math.log10(hi) + 1e-9:
        yy = y(10**e)
        out.append(f'<line x1="{L - 4}" y1="{yy:.1f}" x2="{W - R}" y2="{yy:.1f}" stroke="#ddd"/>')
        out.append(f'<text x="{L - 8}" y="{yy + 4:.1f}" text-anchor="end">1e{int(round(e))}</text>')
        e += 1
    for j in range(1, TRIALS + 1):
        out.append(f'<text x="{x(j):.1f}" y="{H - B + 16}" text-anchor="middle">{j}</text>')
    out.append(f'<text x="{(L + W - R) / 2:.1f}" y="{H - 12}" text-anchor="middle">trial</text>')
    out.append(
        f'<text x="16" y="{(T + H - B) / 2:.1f}" text-anchor="middle" '
        f'transform="rotate(-90 16 {(T + H - B) / 2:.1f})">RMS error, worse joint (rad)</text>'
    )
    for i, (name, rows) in enumerate(series):
        c = colours[i % len(colours)]
        fin = [r for r in rows if r["rms_p50"] is not None and not math.isinf(r["rms_p50"])]
        band = [r for r in fin if r["rms_p95"] is not None and not math.isinf(r["rms_p95"])]
        if band:
            pts = [f"{x(r['trial']):.1f},{y(r['rms_p95']):.1f}" for r in band]
            pts += [f"{x(r['trial']):.1f},{y(r['rms_p5']):.1f}" for r in reversed(band)]
            out.append(f'<polygon points="{" ".join(pts)}" fill="{c}" fill-opacity="0.12" stroke="none"/>')
        if fin:
            pts = " ".join(f"{x(r['trial']):.1f},{y(r['rms_p50']):.1f}" for r in fin)
            out.append(f'<polyline points="{pts}" fill="none" stroke="{c}" stroke-width="2"/>')
        ly = T + 10 + 18 * i
        out.append(f'<line x1="{W - R + 10}" y1="{ly}" x2="{W - R + 30}" y2="{ly}" stroke="{c}" stroke-width="2"/>')
        out.append(f'<text x="{W - R + 35}" y="{ly + 4}">{name}</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", default="target/release/ilcsweep")
    ap.add_argument("--out", default="results/baselines")
    ap.add_argument("--work", default=None)
    args = ap.parse_args()
    if not os.access(args.bin, os.X_OK):
        sys.exit(f"baselines: --bin {args.bin}: not an executable (run `cargo build --release` first)")
    version = ilcsweep(args.bin, ["--version"]).strip()
    work = args.work or tempfile.mkdtemp(prefix="ilcsweep-baselines-")
    os.makedirs(args.out, exist_ok=True)
    tuning, summary, comparisons, report = [], [], [], []
    results = {}
    for setting in SETTINGS:
        for law in LAWS:
            print(f"setting ({setting[0]}), {law[0]}: tuning {law[2]} …", file=sys.stderr)
            value, rows = tune(args.bin, work, setting, law)
            for p, v, obj, dv in rows:
                tuning.append([setting[0], law[0], law[2], v, obj, dv, int(v == value)])
            arms = evaluate(args.bin, work, setting, law, value)
            results[(setting[0], law[0])] = (value, arms, per_trial(arms))
            for r in results[(setting[0], law[0])][2]:
                summary.append([setting[0], law[0], law[2], value] + [r[k] for k in SUMMARY_KEYS])
    write_csv(
        os.path.join(args.out, "tuning.csv"),
        ["setting", "law", "key", "value", "rms_p95_last_trial", "diverged_fraction", "chosen"],
        tuning,
    )
    write_csv(os.path.join(args.out, "summary.csv"), ["setting", "law", "key", "value"] + SUMMARY_KEYS, summary)

    for sname, sdesc, extra in SETTINGS:
        series = [(name, results[(sname, name)][2]) for name, *_ in LAWS]
        svg_figure(os.path.join(args.out, f"setting_{sname}_rms_per_trial.svg"), f"({sname}) {sdesc}", series)
        for pname in PROPOSED:
            prop = results[(sname, pname)]
            for name, *_ in LAWS:
                if name in PROPOSED:
                    continue
                base = results[(sname, name)]
                for what, trial in (("faster", EARLY), ("more accurate", TRIALS)):
                    c = paired(prop[1], base[1], trial)
                    comparisons.append(
                        [sname, pname, name, what, trial] + [c[k] for k in COMPARE_KEYS] + [verdict_of(c)]
                    )
                comparisons.append(
                    [sname, pname, name, "more robust", TRIALS]
                    + [None] * len(COMPARE_KEYS)
                    + [robust_verdict(prop[2], base[2])]
                )
    write_csv(
        os.path.join(args.out, "comparisons.csv"),
        ["setting", "law", "baseline", "question", "trial"] + COMPARE_KEYS + ["verdict"],
        comparisons,
    )
    write_report(args.out, version, results, comparisons)
    if args.work is None:
        shutil.rmtree(work)


SUMMARY_KEYS = [
    "trial", "arms", "diverged", "diverged_fraction", "diverged_lo95", "diverged_hi95",
    "rms_p5", "rms_p50", "rms_p95", "t_track_p50",
]
COMPARE_KEYS = ["share_better", "share_lo95", "share_hi95", "ratio_p50", "ratio_lo95", "ratio_hi95", "ratio_arms"]


def pct(x):
    return "–" if x is None else f"{100 * x:.1f}%"


def write_report(out, version, results, comparisons):
    L = []
    L.append("# The proposed law against classical ILC")
    L.append("")
    L.append(
        f"Generated by `python3 scripts/baselines.py` with `{version}`: the paper's arm, trajectory, "
        f"horizon (10 s), control period (1 ms, RK4) and unit-uniform initial states, {TRIALS} trials, "
        f"the CPU engine (f64). Every law is evaluated on the same {EVAL_ARMS} arms (seed {EVAL_SEED}: "
        "the same initial states, perturbed plants and disturbance in every law, so comparisons are "
        "paired arm by arm), after tuning on other arms (below). The error is the worse joint's RMS "
        "error over the trial (rad); a diverged arm counts as +∞ in every statistic (never dropped), "
        "and its share is given with its Wilson 95% interval. Files: `tuning.csv` (every tuning "
        "point), `summary.csv` (per setting, law and trial), `comparisons.csv` (every verdict with "
        "its figures)."
    )
    L.append("")
    L.append("## How each law was tuned")
    L.append("")
    L.append(
        f"The same effort for every law: one gain, seven values spanning its default (within the monotone bound `validate` prints, for gradient and PD), {TUNE_ARMS} arms on seed "
        f"{TUNE_SEED} (draws the evaluation never sees), `ilcsweep sweep --objective {OBJECTIVE}` "
        "(the p95 over arms of the worse joint's RMS error at the last trial, diverged arms +∞); the "
        "sweep's best point is then evaluated. Tuned separately in each setting. The classical laws "
        "keep the paper's current-trial feedback Γ = diag(200, 200) (`ilc.feedback = true`) beside "
        "their learning update; the proposed law's learning gain is Γ itself (eq. 13 stores the "
        "feedback command), so Γ is what it tunes. Q-filters: `pd` uses the default zero-phase "
        "Butterworth (order 2, 50 Hz); gradient and norm-optimal ILC use the nominal double "
        "integrator's exact adjoint and Riccati gains (docs/model.md §6). `proposed` is the paper's "
        "law as printed (eq. 13–15, the pulse sampled at each control period: its area grows to "
        "10.24 by trial 10, results/paper/REPORT.md); `proposed-averaged` holds the pulse's mean over "
        "each period (area 1), the other reading of the paper."
    )
    L.append("")
    L.append("| law | `law.kind` | tuned | values | chosen in (a) | (b) | (c) |")
    L.append("|---|---|---|---|---|---|---|")
    for name, kind, key, values, what, more in LAWS:
        ch = [fmt(float(results[(s[0], name)][0])) for s in SETTINGS]
        k = f"`{kind}`" + "".join(f", `{m}`" for m in more)
        L.append(f"| {name} | {k} | `{key}`: {what} | {', '.join(values)} | {ch[0]} | {ch[1]} | {ch[2]} |")
    L.append("")
    edges = [
        f"{name} in ({s[0]}) at {fmt(float(results[(s[0], name)][0]))}"
        for name, _, _, values, _, _ in LAWS
        for s in SETTINGS
        if float(results[(s[0], name)][0]) in (float(values[0]), float(values[-1]))
    ]
    L.append(
        "Chosen at an end of its grid (a wider grid might choose better): "
        + ("; ".join(edges) if edges else "none")
        + ". Every tuning point's objective and diverged share are in `tuning.csv`."
    )
    L.append("")
    verdicts = {}
    for c in comparisons:
        verdicts[(c[0], c[1], c[2], c[3])] = c
    for sname, sdesc, extra in SETTINGS:
        L.append(f"## Setting ({sname}): {sdesc}")
        L.append("")
        L.append("`" + " ".join(f"--set {e}" for e in extra) + "`" if extra else "The defaults (`init.redraw = \"every-trial\"`).")
        L.append("")
        L.append(f"![RMS error per trial, setting ({sname})](setting_{sname}_rms_per_trial.svg)")
        L.append("")
        L.append(
            f"| law | RMS trial 1 | RMS trial {EARLY} | lowest RMS (trial) | RMS trial {TRIALS}: p50 [p5, p95] "
            f"| t* trial {TRIALS} p50 (s) | diverged by trial {TRIALS} [95%] |"
        )
        L.append("|---|---|---|---|---|---|---|")
        for name, *_ in LAWS:
            rows = results[(sname, name)][2]
            r1, re, rk = rows[0], rows[EARLY - 1], rows[-1]
            low = min(rows, key=lambda r: (r["rms_p50"], r["trial"]))
            L.append(
                f"| {name} | {fmt(r1['rms_p50'])} | {fmt(re['rms_p50'])} | {fmt(low['rms_p50'])} ({low['trial']}) "
                f"| {fmt(rk['rms_p50'])} "
                f"[{fmt(rk['rms_p5'])}, {fmt(rk['rms_p95'])}] | {fmt(rk['t_track_p50'])} | "
                f"{pct(rk['diverged_fraction'])} [{pct(rk['diverged_lo95'])}, {pct(rk['diverged_hi95'])}] |"
            )
        L.append("")
        L.append(
            "Proposed against each baseline, arm by arm: the share of arms where the proposed law's "
            "error is lower [Wilson 95%], and the median over arms of the ratio proposed/baseline "
            "[distribution-free 95%]. **Faster** reads trial "
            f"{EARLY} (after two learning updates), **more accurate** trial {TRIALS}: yes when the "
            "ratio's interval lies below 1, no when above, not shown when it contains 1. **More robust**: "
            "fewer arms diverged (intervals apart), else a lower p95 of the final error."
        )
        L.append("")
        L.append("| law | baseline | faster: share better, median ratio → verdict | more accurate: share better, median ratio → verdict | more robust |")
        L.append("|---|---|---|---|---|")
        for pname in PROPOSED:
            for name, *_ in LAWS:
                if name in PROPOSED:
                    continue
                cells = []
                for what in ("faster", "more accurate"):
                    c = verdicts[(sname, pname, name, what)]
                    d = dict(zip(COMPARE_KEYS, c[5:-1]))
                    cells.append(
                        f"{pct(d['share_better'])} [{pct(d['share_lo95'])}, {pct(d['share_hi95'])}], "
                        f"{fmt(d['ratio_p50'])} [{fmt(d['ratio_lo95'])}, {fmt(d['ratio_hi95'])}] → **{c[-1]}**"
                    )
                rb = verdicts[(sname, pname, name, "more robust")][-1]
                L.append(f"| {pname} | {name} | {cells[0]} | {cells[1]} | **{rb}** |")
        L.append("")
    L.append("## What this rests on, and what it leaves out")
    L.append("")
    L.append(
        "- One tuned gain per law, seven values, on 128 arms: a coarse, equal budget, not each law's "
        "best possible tuning. `tuning.csv` shows whether a chosen value sits at the edge of its grid "
        "(then a wider grid might do better)."
    )
    L.append(
        "- Setting (c)'s disturbance varies between trials: 3 rad/s on both joints, amplitude "
        "2 ± 0.5 N·m (standard deviation, per joint) and phase ± 0.5 rad, AR(1) across trials "
        "with ρ = 0.5 (docs/model.md §3). The part that differs from trial to trial is what no "
        "ILC law can learn; (c) asks which law suffers least from it and from 20% mismatch."
    )
    L.append(
        "- **Faster** compares the error after two learning updates, and the proposed law's "
        "rectifying pulse already acts within trial 1 (it drives the initial error to the desired "
        "state over the window h): the 'RMS trial 1' column shows how much of the lead exists "
        "before any learning."
    )
    L.append(
        "- The RMS error is over the whole trial, so the transient from x(0) weighs in; in setting (a) "
        "no law can learn that transient away, since x(0) changes in every trial."
    )
    with open(os.path.join(out, "REPORT.md"), "w") as f:
        f.write("\n".join(L) + "\n")


if __name__ == "__main__":
    main()
