"""The Markdown of Tables 9.2 / 9.3 (OUTDIR/tables.md, as in docs/table-9-3.md) and the five wrist
paths (OUTDIR/table-9-3-wrist-paths.png) from OUTDIR/table92.json (table92.py); the thesis's
numbers are typed in from Tables 9.2 and 9.3 and section 9.4.

    PYTHONPATH=. .venv/bin/python tools/thesis_tables/table93.py OUTDIR
"""
import json
import pathlib
import sys

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

OUT = pathlib.Path(sys.argv[1])
d = json.loads((OUT / "table92.json").read_text())
TIMES = [0.04, 0.07, 0.10, 0.13, 0.16, 0.19, 0.22]
ANGLES = [-20, -24, -27, -31, -35, -39, -43, -47, -51]
TH_C = np.array([
    [79.629, 51.467, 46.435, 44.965, 43.275, 42.257, 41.505], [68.834, 47.242, 45.149, 43.711, 42.276, 41.149, 40.266],
    [59.776, 45.966, 44.345, 42.776, 41.275, 40.054, 39.052], [51.763, 45.129, 43.403, 41.782, 40.301, 38.991, 37.881],
    [46.262, 44.434, 42.634, 40.942, 39.386, 37.993, 36.783], [45.614, 43.707, 41.839, 40.083, 38.460, 36.986, 35.690],
    [44.978, 42.997, 41.059, 39.237, 37.565, 36.030, 34.655], [44.360, 42.288, 40.292, 38.423, 36.703, 35.122, 33.676],
    [43.759, 41.613, 39.565, 37.645, 35.877, 34.241, 32.740]])
TH_L = np.array([
    [2.647, 1.945, 1.915, 1.801, 1.699, 1.647, 1.578], [2.455, 1.904, 1.896, 1.824, 1.850, 1.855, 1.847],
    [2.227, 1.991, 1.966, 1.907, 2.029, 2.091, 2.148], [2.188, 2.170, 2.090, 2.132, 2.231, 2.356, 2.478],
    [2.303, 2.152, 2.157, 2.265, 2.434, 2.624, 2.816], [2.359, 2.201, 2.283, 2.455, 2.685, 2.941, 3.205],
    [2.294, 2.269, 2.428, 2.671, 2.958, 3.278, 3.616], [2.262, 2.367, 2.599, 2.903, 3.252, 3.637, 4.051],
    [2.258, 2.474, 2.780, 3.152, 3.567, 4.024, 4.514]])
FIVE = [("piston", 0.04, -51, 43.759, 2.258, (16.678, 6.531, -20.549), 7.382, 62.696, None),
        ("roundest", 0.04, -20, 79.629, 2.647, (41.206, -14.958, -23.465), 25.211, 70.370, 1.291),
        ("Piston Cycle 1-like", 0.17, -31, 39.846, 2.272, (18.824, 2.297, -18.725), -9.258, 90.965, 0.374),
        ("elliptical", 0.22, -20, 41.505, 1.578, (20.484, 1.056, -19.965), -8.321, 101.103, None),
        ("pendulum swing", 0.22, -51, 32.740, 4.514, (17.319, 1.446, -13.974), -29.351, 102.418, None)]
PUSHRIM = {"elliptical": 1.056, "pendulum swing": 4.312}


def cell(rule, t, a):
    for c in d[rule]["cells"]:
        if abs(c["release1_time_s"] - t) < 1e-9 and abs(c["upper_arm_end_deg"] - a) < 1e-9:
            return c


def grid(rule):
    C = np.array([[cell(rule, t, a)["muscle_energy_J"] for t in TIMES] for a in ANGLES])
    L = np.array([[cell(rule, t, a)["impact_loss_J"] for t in TIMES] for a in ANGLES])
    return C, L


out = []
P = out.append
for rule, title in (("None", "old rule (family's edge allowed, lock_margin_deg: null)"),
                    ("0.5", "admissible rule, margin 0.5 deg (default)"), ("1.0", "admissible rule, margin 1.0 deg")):
    C, L = grid(rule)
    rel = (C - TH_C) / TH_C
    P(f"\n### Table 9.2, {title}\n")
    P("Muscle energy (impact loss), J; thesis below in italics. Rows: upper-arm angle at the end of Release 1.\n")
    P("| end angle | " + " | ".join(f"{t:.2f} s" for t in TIMES) + " |")
    P("|---|" + "---|" * len(TIMES))
    for i, a in enumerate(ANGLES):
        P(f"| {a} deg | " + " | ".join(f"{C[i, j]:.3f} ({L[i, j]:.3f})<br>*{TH_C[i, j]:.3f} ({TH_L[i, j]:.3f})*"
                                       for j in range(len(TIMES))) + " |")
    P(f"\nCost: worst {100*np.abs(rel).max():.1f} % (at {TIMES[np.unravel_index(np.abs(rel).argmax(), rel.shape)[1]]} s, "
      f"{ANGLES[np.unravel_index(np.abs(rel).argmax(), rel.shape)[0]]} deg), {int(np.sum(np.abs(rel) <= 0.10))}/63 within 10 %, "
      f"{int(np.sum(np.abs(rel) <= 0.05))}/63 within 5 %; Release 1 >= 0.07 s worst {100*np.abs(rel[:, 1:]).max():.1f} %. "
      f"Impact loss: ours {L.min():.3f}-{L.max():.3f} J, thesis {TH_L.min():.3f}-{TH_L.max():.3f} J; "
      f"{int(np.sum(np.abs(L - TH_L) / TH_L <= 0.10))}/63 within 10 %; {int(np.sum(L > TH_L))}/63 above the thesis's. "
      f"Grid time {d[rule]['seconds']:.1f} s.")
    if rule != "None":
        C0, L0 = grid("None")
        P(f"Change against the old rule: muscle +{(C - C0).min():.4f} to +{(C - C0).max():.4f} J, impact loss "
          f"+{(L - L0).min():.4f} to +{(L - L0).max():.4f} J; {int(np.sum(np.abs(C - C0) < 1e-9))} cells unchanged.")

P("\n### Table 9.3 and the boundary jumps of 9.4 (elbow 160 deg)\n")
P("| stroke | rule | muscle (J) | impact (J) | lock loss (J) | pushrim loss (J) | release jump (J) | R1->R2 (J) | braking (J) "
  "| jumps - losses (J) | dissipated (J) | max shoulder ext (deg) | min elbow (deg) | lock (s) |")
P("|---" * 14 + "|")
for name, t, a, mus, imp, jumps, she, mel, lock in FIVE:
    bal = sum(jumps) - imp
    P(f"| {name} ({t}, {a}) | thesis | {mus:.3f} | {imp:.3f} | {'-' if lock is None else f'{lock:.3f}'} | "
      f"{PUSHRIM.get(name, '-') if name in PUSHRIM else '-'} | {jumps[0]:.3f} | {jumps[1]:.3f} | {jumps[2]:.3f} | {bal:.3f} | - | "
      f"{she:.3f} | {mel:.3f} | - |")
    for rule in ("None", "0.5", "1.0"):
        c = cell(rule, t, a)
        e = c["entries"]
        ch = c["characteristics"]
        lock_loss = -e["elbow lock (release 1)"]
        push_loss = -e["pushrim contact"]
        j = c["jumps"]
        P(f"| | ours, {'old' if rule == 'None' else rule + ' deg'} | {c['muscle_energy_J']:.3f} | {c['impact_loss_J']:.3f} | "
          f"{lock_loss:.3f} | {push_loss:.3f} | {j[0]:.3f} | {j[1]:.3f} | {j[2]:.3f} | {sum(j) - c['impact_loss_J']:.3f} | "
          f"{c['dissipated_J']:.3f} | {ch['max_shoulder_extension_deg']:.3f} | {ch['min_elbow_deg']:.3f} | {c['lock_time_s']:.4f} |")
(OUT / "tables.md").write_text("\n".join(out) + "\n")

fig, axes = plt.subplots(1, 5, figsize=(20, 5.4), sharex=True, sharey=True)
for ax, (name, t, a, *_rest) in zip(axes, FIVE):
    c = cell("0.5", t, a)
    ch = c["characteristics"]
    w = np.array(ch["wrist_path_m"])
    R = ch["pushrim_radius_m"]
    phi = np.linspace(0, 2 * np.pi, 200)
    ax.plot(-R * np.cos(phi), R * np.sin(phi), color="0.7", lw=1, label="pushrim")
    ax.plot(-w[:, 0], w[:, 1], lw=1.6, label="wrist")
    ax.plot(0, 0, "k+")
    ax.set_title(f"{name}\n({t} s, {a} deg, 160 deg)\n{c['muscle_energy_J']:.1f} J muscle, {c['impact_loss_J']:.2f} J impact",
                 fontsize=9)
    ax.set_aspect("equal")
    ax.set_xlabel("forward (m, from the hub)")
axes[0].set_ylabel("up (m, from the hub)")
axes[0].legend(fontsize=8, loc="lower left")
fig.suptitle("Table 9.3: the five wrist paths relative to the hub (admissible rule, margin 0.5 deg); athlete faces right")
fig.tight_layout(rect=(0, 0, 1, 0.92))
fig.savefig(OUT / "table-9-3-wrist-paths.png", dpi=110)
