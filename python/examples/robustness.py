"""Robustness of the paper's learning law to plant mismatch: a sweep over `plant.mismatch`
(each arm's masses, lengths and inertias perturbed by up to ±p) and two learning gains, read
back as a DataFrame, with a figure if matplotlib is installed.

    python python/examples/robustness.py [OUT]

About 6 × 10^7 arm-steps: about 10 s on two CPU cores (a GPU, if wgpu sees one, takes the
whole study at once).
"""

import sys

import ilcsweep

out = sys.argv[1] if len(sys.argv) > 1 else "out/robustness"
study = ilcsweep.sweep(
    {"sim.t_end": 2.0},  # 2 s trials (the paper's are 10 s): a quicker look
    grid={"mismatch": [0.0, 0.1, 0.2, 0.3, 0.4], "gamma": [100, 400]},
    arms=512,
    trials=6,
    seed=1,
    objective="p50-tail",
    out=out,
    force=True,
)

# One row per grid point and trial: the share of arms diverged and the median tail error,
# over every arm (a diverged arm counts as +inf, so a median of inf means half diverged).
s = study.summary
table = s.pivot_table(index=["mismatch", "gamma"], columns="trial", values="tail1_p50")
print("median tail error of joint 1 (rad), by trial:")
print(table.to_string(float_format=lambda v: f"{v:.2e}"))
print()
print("ranking (best first; ≈: not distinguishably worse than the best):")
r = study.ranking
print(r[["rank", "mismatch", "gamma", "objective", "ci_lo", "ci_hi", "indistinguishable_from_best",
         "diverged_fraction"]].to_string(index=False))

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print(f"\nwrote {study.path} (install matplotlib for robustness.png)")
else:
    last = s[s["trial"] == s["trial"].max()]
    fig, ax = plt.subplots(figsize=(6, 4))
    for gamma, g in last.groupby("gamma"):
        ax.semilogy(g["mismatch"], g["tail1_p50"], "o-", label=f"Γ = {gamma:g}")
    ax.set_xlabel("plant mismatch p (each parameter × (1 + U(−p, p)))")
    ax.set_ylabel(f"median tail error, joint 1, trial {int(last['trial'].max())} (rad)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(f"{out}/robustness.png", dpi=120)
    print(f"\nwrote {study.path} and {out}/robustness.png")
