"""results/REPORT.md and its plots, from the experiments' results (magbench compare) and the benchmark JSON.

Run by scripts/main_job.sh with /usr/bin/python3 (Debian's python3-matplotlib). Everything here is computed
from the files it reads; the verdicts are rules applied to the measured numbers, stated with them.

`report.py inspect SAMPLES.csv PREFIX FIELD` (run by `magbench inspect --plot`) draws one recording instead: the
raw and the corrected samples in three orthogonal projections, and their magnitude histograms.
"""
import csv
import json
import pathlib
import sys

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["svg.hashsalt"] = "magbench"  # deterministic SVG ids
import matplotlib.pyplot as plt  # noqa: E402



def plot_recording(samples_csv, prefix, field):
    import numpy as np

    data = np.loadtxt(samples_csv, delimiter=",", skiprows=1, ndmin=2)
    dim = data.shape[1] // 2
    raw, corrected = data[:, :dim], data[:, dim:]
    names = "XYZ"
    pairs = [(0, 1)] if dim == 2 else [(0, 1), (1, 2), (0, 2)]
    fig, axes = plt.subplots(2, len(pairs) + 1, figsize=(3.2 * (len(pairs) + 1), 6.4))
    for row, (points, label) in enumerate(((raw, "raw"), (corrected, "corrected"))):
        for col, (a, b) in enumerate(pairs):
            ax = axes[row][col]
            ax.plot(points[:, a], points[:, b], ".", ms=1, rasterized=True)
            if row == 1:
                t = np.linspace(0, 2 * np.pi, 200)
                ax.plot(field * np.cos(t), field * np.sin(t), "k", lw=0.6)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel(f"{label} {names[a]}")
            ax.set_ylabel(f"{label} {names[b]}")
        magnitude = np.linalg.norm(points - (points.mean(axis=0) if row == 0 else 0), axis=1)
        ax = axes[row][-1]
        ax.hist(magnitude, bins=60)
        if row == 1:
            ax.axvline(field, color="k", lw=0.8)
        ax.set_xlabel("|raw - mean|" if row == 0 else "|corrected| (line: the field)")
    fig.tight_layout()
    for ext in ("png", "svg"):
        fig.savefig(f"{prefix}.{ext}", dpi=100, metadata={"Date": None} if ext == "svg" else {"Software": None})


if len(sys.argv) == 5 and sys.argv[1] == "inspect":
    plot_recording(sys.argv[2], sys.argv[3], float(sys.argv[4]))
    sys.exit(0)

results = pathlib.Path(sys.argv[1])
plots = results / "plots"
plots.mkdir(exist_ok=True)


def load(name):
    path = results / name / "results.json"
    return json.loads(path.read_text())["rows"] if path.exists() else None


def save(fig, name, folder="plots"):
    # folder "timing" for plots of timings, which differ from run to run (results/timing/ holds all of those).
    for ext in ("png", "svg"):
        fig.savefig(results / folder / f"{name}.{ext}", dpi=110,
                    metadata={"Date": None} if ext == "svg" else {"Software": None})
    plt.close(fig)
    return f"{folder}/{name}.png"


def solvers_of(rows):
    seen = []
    for r in rows:
        if r["solver"] not in seen:
            seen.append(r["solver"])
    return seen


def series(rows, axis, figure, solver):
    """(x, y) over the cells where the solver converged at least once."""
    xs, ys = [], []
    for r in rows:
        if r["solver"] == solver and r["failures"] < r["trials"] and r[figure] > 0:
            xs.append(axis(r["cell"]))
            ys.append(r[figure])
    return xs, ys


def bound_series(rows, axis, figure, reference="ml"):
    """The RMS bound per cell, recovered from the reference solver's ratio (error / bound)."""
    xs, ys = [], []
    for r in rows:
        ratio = r[figure.replace("_rms", "_over_bound")]
        if r["solver"] == reference and ratio > 0:
            xs.append(axis(r["cell"]))
            ys.append(r[figure] / ratio)
    return xs, ys


def error_plot(rows, axis, figure, xlabel, ylabel, name, logx=True, skip=("sphere",)):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for solver in solvers_of(rows):
        if solver in skip:
            continue
        xs, ys = series(rows, axis, figure, solver)
        if xs:
            ax.plot(xs, ys, marker="o", ms=3, label=solver)
    bx, by = bound_series(rows, axis, figure)
    if bx:
        ax.plot(bx, by, "k--", lw=1.5, label="Cramer-Rao bound")
    ax.set_xscale("log" if logx else "linear")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return save(fig, name)


def section(title, name, rows, axis, figure, xlabel, ylabel, logx=True, intro=()):
    """A heading, an optional note, the error plot with the bound, and the experiment's table."""
    plot = error_plot(rows, axis, figure, xlabel, ylabel, f"{name}_{figure.split('_')[0]}", logx=logx)
    return [f"## {title}", "", *intro, f"![{ylabel}]({plot})", "", table(name), ""]


def table(name):
    text = (results / name / "SUMMARY.md").read_text().split("\n")
    body = [line for line in text if line.startswith("|")]
    return "\n".join(body)


out = ["# MagBench report", "",
       "Generated by `scripts/main_job.sh` (`scripts/report.py`); do not edit. Every number is measured by the "
       "experiments in `bench/experiments/` (`magbench compare`, fixed seeds) and the benchmarks; the trial counts "
       "are the experiments' own (the reduced mode of the main job). Errors: RMS over the trials that converged "
       "(95th percentile in brackets); `/ bound` is the RMS error over the RMS Cramer-Rao bound of the same trials.",
       ""]
header_length = len(out)
verdicts = []

# --- The speed claim: time per calibration from the benchmarks.
bench_path = results / "timing" / "bench_time.json"
speed = {}
if bench_path.exists():
    runs = json.loads(bench_path.read_text())
    med = {b["run_name"]: b["real_time"] for b in runs["benchmarks"]
           if b.get("run_type") == "aggregate" and b.get("aggregate_name") == "median"}
    for n in ("10000", "100000"):
        kernel = med.get(f"kernel/moments/{n}")
        if kernel:
            speed[n] = {name.split("/")[1]: t / kernel for name, t in med.items()
                        if name.startswith("calibrate/") and name.endswith(f"/{n}")}
if speed.get("10000"):
    s = speed["10000"]
    linear = {k: v for k, v in s.items() if k in ("merayo", "ellipsoid", "als")}
    fastest = min(linear, key=linear.get)
    ratio = s["iterative"] / linear[fastest]
    word = "not faster" if ratio > 1.05 else ("as fast" if ratio > 0.95 else "faster")
    speed_text = (
        f"**Faster than the linear methods?** {word.capitalize()}: at N = 10^4 the paper's iteration (run on the "
        f"one-pass moments) costs {s['iterative']:.2f} reference-kernel passes, the fastest linear fit ({fastest}) "
        f"{linear[fastest]:.2f}, the nonlinear refinement `ceres` {s.get('ceres', float('nan')):.1f} "
        "(`results/timing/ratios_time.md`). Every single-pass method is bound by the same pass over the data; "
        "done naively (a pass per iteration) the iteration would cost its iteration count in passes.")
    # Timings differ from run to run: this verdict lives beside them, so that REPORT.md keeps its bytes.
    (results / "timing" / "speed_verdict_time.md").write_text("# The paper's speed claim, measured\n\n" + speed_text + "\n")
    verdicts.append("**Faster than the linear methods?** Measured in `results/timing/speed_verdict_time.md` (timings "
                    "differ from run to run, so the verdict lives beside them).")

# --- The paper's Fig. 3: the default scenario's raw samples and the iteration's correction of them.
raw_path = pathlib.Path(sys.argv[2]) / "default.csv" if len(sys.argv) > 2 else None
cal_path = results / "quickstart" / "default" / "iterative.json"
if raw_path is not None and raw_path.exists() and cal_path.exists():
    import numpy as np

    raw = np.loadtxt(raw_path, delimiter=",", skiprows=1)[:, -3:]
    cal = json.loads(cal_path.read_text())
    corrected = (np.array(cal["matrix"]) @ (raw - np.array(cal["offset"])).T).T
    fig = plt.figure(figsize=(10, 4.2))
    for k, (points, title) in enumerate(((raw, "raw samples (uT)"), (corrected, "corrected by the iteration (uT)"))):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        ax.scatter(points[:, 0], points[:, 1], points[:, 2], s=1.5)
        ax.set_title(title, fontsize=9)
        ax.set_box_aspect((1, 1, 1))
    ax = fig.add_subplot(1, 3, 3)
    ax.plot(np.linalg.norm(raw - raw.mean(axis=0), axis=1), ".", ms=1.5, label="|raw - mean|")
    ax.plot(np.linalg.norm(corrected, axis=1), ".", ms=1.5, label="|corrected|")
    ax.axhline(cal["field"], color="k", lw=0.8)
    ax.set_xlabel("sample")
    ax.set_ylabel("magnitude (uT)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    spread_raw = float(np.std(np.linalg.norm(raw - raw.mean(axis=0), axis=1)))
    spread_cor = float(np.std(np.linalg.norm(corrected, axis=1)))
    out += ["## Full-sphere correction (the paper's Fig. 3)", "",
            f"![raw and corrected samples]({save(fig, 'fig3_point_clouds')})", "",
            f"The default scenario (`simulate/scenarios/default.json`, every error term, 1000 uniform samples): the "
            f"spread of the magnitude about the centre is {spread_raw:.3g} uT raw and {spread_cor:.3g} uT after the "
            f"iteration's calibration (the noise is 0.05 uT per axis).", ""]

# --- Samples.
rows = load("samples")
if rows:
    n_of = lambda cell: cell["sampling.samples"]  # noqa: E731
    out += section("Accuracy against the number of samples (the paper's speed claim)", "samples", rows, n_of,
                   "magnitude_rms", "samples N", "RMS corrected-magnitude error (field units)")
    needed = {}
    for solver in solvers_of(rows):
        ok = [int(r["cell"]["sampling.samples"]) for r in rows if r["solver"] == solver and r["failures"] == 0
              and 0 < r["magnitude_over_bound"] <= 1.1]
        needed[solver] = min(ok) if ok else None
    others = {k: v for k, v in needed.items() if k not in ("iterative", "sphere") and v is not None}
    if needed.get("iterative") and others:
        best = min(others.values())
        word = "fewer" if needed["iterative"] < best else ("as few" if needed["iterative"] == best else "more")
        verdicts.append(
            f"**Fewer samples?** It needs {word}: the smallest swept N at which the iteration's corrected-magnitude "
            f"RMS error is within 10 % of the bound (and no trial fails) is {needed['iterative']}; for the others: "
            + ", ".join(f"{k} {v}" for k, v in needed.items() if k not in ("iterative", "sphere")) + ".")
    time_path = results / "timing" / "samples_time.csv"
    if time_path.exists():
        with time_path.open() as f:
            trows = list(csv.DictReader(f))
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for solver in solvers_of(rows):
            pts = [(int(r["sampling.samples"]), float(r["median_time_s"])) for r in trows if r["solver"] == solver]
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", ms=3, label=solver)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("samples N")
        ax.set_ylabel("median wall time per calibration (s)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        out += [f"![time vs N]({save(fig, 'time_vs_samples', 'timing')}) (timings: this machine, this run)", ""]

# --- Coverage.
rows = load("coverage")
if rows:
    angle = lambda cell: cell["sampling"].get("cap_half_angle_deg", 180.0)  # noqa: E731
    out += section("Partial coverage (the paper's Fig. 4)", "coverage", rows, angle, "offset_rms", "cap half-angle (deg)",
                   "RMS offset error (raw units)", logx=False, intro=("Cap half-angle 180 is the full sphere.", ""))

# --- Noise.
rows = load("noise")
if rows:
    sigma = lambda cell: cell["noise.sigma"]  # noqa: E731
    out += section("Noise", "noise", rows, sigma, "magnitude_rms", "noise sigma (raw units; field 50)",
                   "RMS corrected-magnitude error")

# --- Outliers.
rows = load("outliers")
if rows:
    out += ["## Outliers", "", table("outliers"), ""]

# --- Hard iron.
rows = load("hard_iron")
if rows:
    size = lambda cell: round(sum(c * c for c in cell["sensor.hard_iron"]) ** 0.5 / 50.0, 3)  # noqa: E731
    out += section("Hard iron", "hard_iron", rows, size, "offset_rms", "hard iron / field", "RMS offset error (raw units)",
                   intro=("The hard iron column is the vector in field units (field 50).", ""))
    it = [r for r in rows if r["solver"] == "iterative"]
    strict = [r for r in rows if r["solver"] == "iterative strict"]
    worst = max(r["offset_over_bound"] for r in it if r["failures"] < r["trials"]) if it else None
    fails = int(sum(r["failures"] for r in it))
    if it:
        holds = fails == 0 and worst is not None and worst <= 1.2
        verdicts.append(
            f"**Removes hard-iron interference?** {'Yes' if holds else 'Not everywhere'}: from 0.1x to 10x the field the "
            f"iteration's offset error stays within {worst:.2f}x the bound with {fails} failed trials "
            f"(default options, which take a centre-only step when the increment matrix is not positive definite).")
    if strict:
        sf = [(size(r["cell"]), int(r["failures"]), int(r["trials"])) for r in strict]
        verdicts.append(
            "**No restriction on the initial values?** The iteration needs no start, but as printed (`strict=on`) it "
            "fails when the hard iron is too large: failed trials by hard iron / field: "
            + ", ".join(f"{h}x: {f} of {t}" for h, f, t in sf) + ".")

# --- A time-varying disturbance: the offset drifts during the recording.
rows = load("drift")
if rows:
    drift = lambda cell: cell["drift.offset"] / 50.0  # noqa: E731
    largest = [r for r in rows if r["cell"]["drift.offset"] == max(x["cell"]["drift.offset"] for x in rows)]
    worst = min((r for r in largest if r["solver"] != "sphere"), key=lambda r: r["offset_rms"])
    by_name = {r["solver"]: r for r in largest}
    robust = ""
    if "ceres huber" in by_name and "ceres" in by_name:
        gain = by_name["ceres"]["offset_rms"] / by_name["ceres huber"]["offset_rms"]
        robust = (f"`ceres huber` is {'no better' if gain < 1.1 else f'{gain:.1f}x better'} than `ceres` there "
                  f"({by_name['ceres huber']['offset_rms']:.3g} against {by_name['ceres']['offset_rms']:.3g})"
                  + (": drifted samples are not outliers but a consistent bias." if gain < 1.1 else "."))
    out += section("A drifting offset (time-varying disturbance)", "drift", rows, drift, "offset_rms",
                   "offset drift over the recording / field", "RMS offset error (raw units)", logx=False,
                   intro=("No solver here models a moving offset: each fits one ellipsoid to samples whose centre "
                          f"moved. With a drift of {drift(worst['cell']):.0%} of the field, the most accurate "
                          f"(`{worst['solver']}`) is off by {worst['offset_rms']:.3g} (RMS, raw units), "
                          f"{worst['offset_over_bound']:.0f} times the noise-only bound. " + robust, ""))

# --- The paper's Tables 1 and 2, beside ours.
# Wang et al., Tables 1-2 (../shared/docs/PAPER.md): height (cm) -> (mean |Bh|, RMSE), mG, objects A and B.
PAPER_TABLES = {
    "A": {0: (275.52, 0.2954), 5: (276.64, 0.1711), 10: (276.39, 0.1640), 20: (276.56, 0.1717),
          30: (276.72, 0.1707), 40: (276.82, 0.1554), 50: (276.95, 0.1681), 60: (276.67, 0.1647)},
    "B": {0: (276.98, 0.2791), 5: (276.63, 0.1721), 10: (276.60, 0.1778), 20: (276.71, 0.1701),
          30: (276.58, 0.1781), 40: (276.59, 0.1692), 50: (276.62, 0.1650), 60: (276.67, 0.1653)},
}
rows = load("planar_objects")
if rows:
    def find(obj, height, solver):
        for r in rows:
            if (r["solver"] == solver and r["cell"]["disturbance.object"] == obj
                    and r["cell"]["disturbance.distance_cm"] == height):
                return r
        return None

    out += ["## The paper's Tables 1 and 2 (rotation in the horizontal plane above iron objects)", "",
            "The paper's mean |Bh| and RMSE after compensation, beside ours (mG, reference 276.67): `RMSE` is the "
            "RMS of |corrected| - reference over the calibration's own 360 samples (the residual, which is what "
            "the paper can have measured), `error` the RMS corrected-magnitude error of the same calibration on "
            "fresh noise-free headings (its real accuracy, which needs the truth). Fitted with the reference "
            "magnitude, the mean of |Bh| over the samples is the reference by construction, so the paper's means "
            "below 276.67 (275.52 at 0 cm over A) cannot come from its own calibration data.", ""]
    for obj in ("A", "B"):
        out += [f"Object {obj}:", "",
                "| height (cm) | paper mean | paper RMSE | iterative RMSE | iterative error | als RMSE | als error "
                "| ml RMSE | ml error |", "|---|---|---|---|---|---|---|---|---|"]
        for height, (mean, rmse) in PAPER_TABLES[obj].items():
            cells = []
            for solver in ("iterative", "als", "ml"):
                r = find(obj, height, solver)
                ok = r is not None and r["failures"] < r["trials"]
                cells += [f"{r['residual_rms']:.4f}" if ok else "-", f"{r['magnitude_rms']:.4f}" if ok else "-"]
            out.append(f"| {height} | {mean:.2f} | {rmse:.4f} | " + " | ".join(cells) + " |")
        out.append("")
    out += ["All planar solvers:", "", table("planar_objects"), ""]

# --- Bound ratios.
if (results / "bound_ratios" / "SUMMARY.md").exists():
    out += ["## Every solver against the Cramer-Rao bound", "", table("bound_ratios"), ""]

# --- The iteration's convergence.
history_path = results / "quickstart" / "default" / "iterative.json"
if history_path.exists():
    history = json.loads(history_path.read_text()).get("history", [])
    if history:
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.semilogy([h["increment_norm"] for h in history], marker="o", label="|C_inc - I|_F")
        ax.semilogy([max(h["offset_increment"], 1e-17) for h in history], marker="s", label="|offset increment| / field")
        ax.set_xlabel("iteration")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        out += ["## The iteration's convergence (default scenario)", "",
                f"![convergence]({save(fig, 'iterative_convergence')})", ""]

out[header_length:header_length] = ["## Verdicts on the paper's claims", ""] + [f"- {v}" for v in verdicts] + [""]
(results / "REPORT.md").write_text("\n".join(out) + "\n")
