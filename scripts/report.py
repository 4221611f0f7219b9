"""results/REPORT.md and its plots, from the experiments' results (magbench compare) and the benchmark JSON.

Run by scripts/main_job.sh with /usr/bin/python3 (Debian's python3-matplotlib). Everything here is computed
from the files it reads; the verdicts are rules applied to the measured numbers, stated with them.

`report.py inspect SAMPLES.csv OUT.png OUT.svg FIELD` (run by `magbench inspect --plot`) draws one recording
instead: the raw and the corrected samples in three orthogonal projections, and their magnitude histograms.
`report.py calibrate SAMPLES.csv OUT.png OUT.svg FIELD TITLE` (run by `magbench calibrate --plot`) draws the
calibration being written: the raw and corrected samples in three projections, the magnitude histograms before and
after, and the coverage map of the corrected directions over MotionCal's 100 equal-area regions. SAMPLES.csv has
the raw columns then the corrected ones (x,y,z,cx,cy,cz, or x,y,cx,cy); the pictures are written to the names
given, whatever their extension (magbench gives temporaries and renames them).
"""
import csv
import json
import math
import pathlib
import re
import sys

import matplotlib

matplotlib.use("Agg")
matplotlib.rcParams["svg.hashsalt"] = "magbench"  # deterministic SVG ids
import matplotlib.pyplot as plt  # noqa: E402



def save_figure(fig, png, svg):
    fig.savefig(png, format="png", dpi=100, metadata={"Software": None})
    fig.savefig(svg, format="svg", metadata={"Date": None})
    plt.close(fig)


def read_samples(samples_csv):
    import numpy as np

    data = np.loadtxt(samples_csv, delimiter=",", skiprows=1, ndmin=2)
    dim = data.shape[1] // 2
    return data[:, :dim], data[:, dim:]


def plot_recording(samples_csv, png, svg, field):
    import numpy as np

    raw, corrected = read_samples(samples_csv)
    dim = raw.shape[1]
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
    save_figure(fig, png, svg)


# MotionCal's 100 equal-area regions of the sphere (firmware/gates.cpp numbers them the same way): in z =
# sin(latitude), a polar cap above 0.98, 15 regions to 0.68 and 34 to the equator in each hemisphere.
MOTIONCAL_ZONES = ((0.98, 1.0, 1), (0.68, 0.98, 15), (0.0, 0.68, 34), (-0.68, 0.0, 34), (-0.98, -0.68, 15), (-1.0, -0.98, 1))


def coverage_map(ax, corrected):
    """The corrected directions on an equal-area map (longitude against sin(latitude)), each region shaded by
    whether a direction falls in it."""
    import numpy as np
    from matplotlib.patches import Rectangle

    unit = corrected / np.linalg.norm(corrected, axis=1, keepdims=True)
    lon = np.degrees(np.arctan2(unit[:, 1], unit[:, 0]))
    z = unit[:, 2]
    hit_count = 0
    for z0, z1, count in MOTIONCAL_ZONES:
        in_zone = (z > z0) & (z <= z1) if z0 >= 0 else (z >= z0) & (z < z1)
        cell = np.clip(np.floor((lon[in_zone] + 180.0) * count / 360.0), 0, count - 1)
        for k in range(count):
            hit = bool(np.any(cell == k))
            hit_count += hit
            ax.add_patch(Rectangle((-180.0 + 360.0 * k / count, z0), 360.0 / count, z1 - z0, lw=0.5, edgecolor="white",
                                   facecolor="#b9dcb9" if hit else "#f2b8b0"))
    ax.plot(lon, z, ".", ms=1.5, color="#1f4e79", rasterized=True)
    ax.set_xlim(-180, 180)
    ax.set_ylim(-1, 1)
    latitudes = [-90, -45, -20, 0, 20, 45, 90]
    ax.set_yticks(np.sin(np.radians(latitudes)), [str(v) for v in latitudes])
    ax.set_xticks(range(-180, 181, 45))
    ax.set_xlabel("longitude of the corrected direction (deg, atan2(y, x))")
    ax.set_ylabel("latitude (deg; equal-area scale)")
    ax.set_title(f"coverage: {hit_count} of MotionCal's 100 equal-area regions hold a direction (green; red: empty)")


def heading_coverage(ax, corrected):
    import numpy as np

    heading = np.degrees(np.arctan2(corrected[:, 1], corrected[:, 0])) % 360.0
    counts, edges = np.histogram(heading, bins=36, range=(0.0, 360.0))
    ax.bar(edges[:-1], counts, width=10.0, align="edge", color=["#1f77b4" if c else "#f2b8b0" for c in counts])
    for left in edges[:-1][counts == 0]:
        ax.axvspan(left, left + 10.0, color="#f2b8b0", lw=0)
    ax.set_xlim(0, 360)
    ax.set_xticks(range(0, 361, 45))
    ax.set_xlabel("heading of the corrected sample (deg, atan2(y, x))")
    ax.set_ylabel("samples per 10-degree sector")
    ax.set_title(f"coverage: {int(np.count_nonzero(counts))} of 36 ten-degree sectors hold a heading (red: empty)")


def plot_calibration(samples_csv, png, svg, field, title):
    import numpy as np

    raw, corrected = read_samples(samples_csv)
    dim = raw.shape[1]
    names = "XYZ"
    pairs = [(0, 1)] if dim == 2 else [(0, 1), (1, 2), (0, 2)]
    columns = len(pairs) + 1
    fig = plt.figure(figsize=(3.6 * columns, 10.5))
    grid = fig.add_gridspec(3, columns, height_ratios=(1, 1, 1.1))
    t = np.linspace(0, 2 * np.pi, 200)
    for row, (points, label) in enumerate(((raw, "raw"), (corrected, "corrected"))):
        for col, (a, b) in enumerate(pairs):
            ax = fig.add_subplot(grid[row, col])
            ax.plot(points[:, a], points[:, b], ".", ms=1, rasterized=True)
            if row == 1:
                ax.plot(field * np.cos(t), field * np.sin(t), "k", lw=0.6)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"{label} {names[a]}-{names[b]}" + (" (circle: the field)" if row == 1 else ""), fontsize=10)
            ax.set_xlabel(f"{label} {names[a]}")
            ax.set_ylabel(f"{label} {names[b]}")
    # Magnitudes relative to what they should be, so that before and after share a scale: about the raw
    # samples' centroid before, over the field after.
    before = np.linalg.norm(raw - raw.mean(axis=0), axis=1)
    before = before / before.mean()
    after = np.linalg.norm(corrected, axis=1) / field
    for row, (values, label, xlabel) in enumerate((
            (before, "before", "|raw - mean of raw| / its mean"),
            (after, "after", "|corrected| / field"))):
        ax = fig.add_subplot(grid[row, columns - 1])
        ax.hist(values, bins=60, color="#7f7f7f" if row == 0 else "#1f77b4")
        ax.axvline(1.0, color="k", lw=0.8)
        rms = 100.0 * float(np.sqrt(np.mean((values - 1.0) ** 2)))
        ax.set_title(f"magnitude {label}: {rms:.3g} % rms from 1", fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("samples")
    ax = fig.add_subplot(grid[2, :])
    if dim == 3:
        coverage_map(ax, corrected)
    else:
        heading_coverage(ax, corrected)
    fig.suptitle(f"{title}; field {field:.6g}")
    fig.tight_layout()
    save_figure(fig, png, svg)


if len(sys.argv) == 6 and sys.argv[1] == "inspect":
    plot_recording(sys.argv[2], sys.argv[3], sys.argv[4], float(sys.argv[5]))
    sys.exit(0)
if len(sys.argv) == 7 and sys.argv[1] == "calibrate":
    plot_calibration(sys.argv[2], sys.argv[3], sys.argv[4], float(sys.argv[5]), sys.argv[6])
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
        ratio = r.get(figure.replace("_rms", "_over_bound"), 0)  # the heading error has no bound
        if r["solver"] == reference and ratio > 0:
            xs.append(axis(r["cell"]))
            ys.append(r[figure] / ratio)
    return xs, ys


MARKERS = "osD^vP*Xph"
LINESTYLES = ("-", "--", "-.", ":")


def style(k):
    """The k-th solver's line: its own marker, line style and marker size (the first drawn largest and hollow),
    so that solvers whose results coincide (iterative and twostep run the same moments) stay visible."""
    return {"marker": MARKERS[k % len(MARKERS)], "linestyle": LINESTYLES[k % len(LINESTYLES)],
            "ms": max(3.0, 9.0 - 0.8 * k), "mfc": "none", "lw": 1.2}


def error_plot(rows, axis, figure, xlabel, ylabel, name, logx=True, skip=("sphere",)):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ys_all = []
    for k, solver in enumerate(s for s in solvers_of(rows) if s not in skip):
        xs, ys = series(rows, axis, figure, solver)
        if xs:
            ax.plot(xs, ys, label=solver, **style(k))
            ys_all += ys
    bx, by = bound_series(rows, axis, figure)
    if bx:
        ax.plot(bx, by, "k--", lw=1.5, label="Cramer-Rao bound")
        ys_all += by
    ax.set_xscale("log" if logx else "linear")
    # A log axis over less than a factor 3 shows only offset labels (and pushed the y label off the figure).
    if ys_all and max(ys_all) / min(ys_all) > 3.0:
        ax.set_yscale("log")
    else:
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3), useOffset=False)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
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
        # The reference kernel (bench/reference_moments.cpp) where the run has it, else MagBench's own pass.
        kernel = med.get(f"BM_Moments/{n}") or med.get(f"kernel/moments/{n}")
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
    # The table holds the numbers too, marked as this run's (they vary; results/timing/ keeps the full file).
    verdicts.append(("Faster than the linear methods (claim 3)",
                     f"{word.capitalize()} (this run): at N = 10^4 the iteration costs {s['iterative']:.2f} kernel passes, "
                     f"{fastest} {linear[fastest]:.2f}, `ceres` {s.get('ceres', float('nan')):.1f}; every single-pass "
                     "method is bound by the same pass over the data",
                     "[timing/ratios_time.md](timing/ratios_time.md), [timing/time_vs_samples.png](timing/time_vs_samples.png)"))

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
    verdicts.append(("Fig. 3: the distorted ellipsoid becomes a sphere (claim 1)",
                     f"Yes: on the default scenario the magnitude spread falls from {spread_raw:.3g} uT to "
                     f"{spread_cor:.3g} uT, the noise level (0.05 uT per axis)", "`plots/fig3_point_clouds.png`"))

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
        verdicts.append((
            "Fewer samples (claim 3)",
            f"It needs {word}: the smallest swept N at which the iteration's corrected-magnitude RMS error is within "
            f"10 % of the bound (and no trial fails) is {needed['iterative']}; for the others: "
            + ", ".join(f"{k} {v}" for k, v in needed.items() if k not in ("iterative", "sphere")),
            "`plots/samples_magnitude.png`"))
    time_path = results / "timing" / "samples_time.csv"
    if time_path.exists():
        with time_path.open() as f:
            trows = list(csv.DictReader(f))
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for k, solver in enumerate(solvers_of(rows)):
            pts = [(int(r["sampling.samples"]), float(r["median_time_s"])) for r in trows if r["solver"] == solver]
            ax.plot([p[0] for p in pts], [p[1] for p in pts], label=solver, **style(k))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("samples N")
        ax.set_ylabel("median wall time per calibration (s)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        out += [f"![time vs N]({save(fig, 'time_vs_samples', 'timing')}) (timings: this machine, this run)", ""]

# --- Coverage.
rows = load("coverage")
if rows:
    angle = lambda cell: cell["sampling"].get("cap_half_angle_deg", 180.0)  # noqa: E731
    out += section("Partial coverage (the paper's Fig. 4)", "coverage", rows, angle, "offset_rms", "cap half-angle (deg)",
                   "RMS offset error (raw units)", logx=False, intro=("Cap half-angle 180 is the full sphere.", ""))
    by_angle = {}
    for r in rows:
        by_angle.setdefault(angle(r["cell"]), {})[r["solver"]] = r
    def ratio(r):
        return "fails every trial" if r["failures"] == r["trials"] else f"{r['offset_over_bound']:.2g}x the bound"
    within = [a for a, cell in by_angle.items() if "iterative" in cell and cell["iterative"]["failures"] == 0
              and cell["iterative"]["offset_over_bound"] <= 1.2]
    narrowest = min(by_angle)
    others = [f"{a:g} deg: {ratio(cell['iterative'])} (als {ratio(cell['als'])})" for a, cell in sorted(by_angle.items(), reverse=True)
              if a < min(within, default=180.0) and "iterative" in cell and "als" in cell]
    verdicts.append((
        "Fig. 4: corrected from part of the directions (claim 1)",
        (f"Only on wide caps: the iteration's offset error is within 1.2x the bound down to a cap of "
         f"{min(within):g} degrees (half-angle); narrower: " + "; ".join(others)
         if within and narrowest < min(within) else
         f"Yes: within 1.2x the bound on every cap down to {narrowest:g} degrees"),
        "`plots/coverage_offset.png`"))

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
        verdicts.append((
            "Removes hard-iron interference (claim 2)",
            f"{'Yes' if holds else 'Not everywhere'}: from 0.1x to 10x the field the iteration's offset error stays "
            f"within {worst:.2f}x the bound with {fails} failed trials (default options, which take a centre-only step "
            "when the increment matrix is not positive definite)",
            "`plots/hard_iron_offset.png`"))
    if strict:
        sf = [(size(r["cell"]), int(r["failures"]), int(r["trials"])) for r in strict]
        verdicts.append((
            "No restriction on the initial values (claim 4)",
            "The iteration needs no start, but as printed (`strict=on`) it fails when the hard iron is too large: "
            "failed trials by hard iron / field: " + ", ".join(f"{h}x: {f} of {t}" for h, f, t in sf),
            "`plots/hard_iron_offset.png` (`iterative strict` ends where it fails)"))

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
# Wang et al., Tables 1-2 (docs/algorithms.md, References): height (cm) -> (mean |Bh|, RMSE), mG, objects A and B.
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
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    ours = {}
    for ax, obj in zip(axes, ("A", "B")):
        heights = sorted(PAPER_TABLES[obj])
        ax.plot(heights, [PAPER_TABLES[obj][h][1] for h in heights], "ks-", mfc="none", label="paper's RMSE")
        for k, solver in enumerate(("iterative", "als", "ml")):
            pts = [(h, find(obj, h, solver)) for h in heights]
            pts = [(h, r) for h, r in pts if r is not None and r["failures"] < r["trials"]]
            ax.plot([h for h, _ in pts], [r["residual_rms"] for _, r in pts], label=f"{solver} RMSE (residual)", **style(k))
            if solver == "iterative":
                ours[obj] = {h: r["residual_rms"] for h, r in pts}
        ax.set_title(f"object {obj}", fontsize=9)
        ax.set_xlabel("height above the object (cm)")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("RMSE of |Bh| after compensation (mG)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    out += [f"![RMSE by height]({save(fig, 'planar_objects_rmse')})", ""]
    out += ["All planar solvers:", "", table("planar_objects"), ""]
    if ours.get("A") and ours.get("B"):
        far = [v for obj in ("A", "B") for h, v in ours[obj].items() if h >= 5]
        paper_far = [PAPER_TABLES[obj][h][1] for obj in ("A", "B") for h in PAPER_TABLES[obj] if h >= 5]
        verdicts.append((
            "Tables 1-2: nearby iron compensated at every height (claim 2)",
            f"Reproduced in size: from 5 cm up the iteration leaves an RMSE of {min(far):.3f}-{max(far):.3f} mG "
            f"(paper {min(paper_far):.3f}-{max(paper_far):.3f}); at 0 cm {ours['A'].get(0, float('nan')):.3f} (A) and "
            f"{ours['B'].get(0, float('nan')):.3f} (B) against the paper's 0.295 and 0.279; the paper's means below "
            "276.67 mG cannot come from its own calibration data (see the section)",
            "`plots/planar_objects_rmse.png`"))

# --- What firmware ships (ArduPilot, PX4, MotionCal emulations) against the best batch fits.
rows = load("firmware")
if rows:
    FIRMWARE = [s for s in ("ardupilot", "px4", "motioncal") if s in solvers_of(rows)]
    BEST = [s for s in ("ellipsoid", "als", "ml") if s in solvers_of(rows)]
    field = 50.0  # the default scenario's field, uT

    def cell_name(cell):
        s = cell["sampling"]
        if s["pattern"] == "uniform":
            return f"N = {s['samples']:g}, uniform"
        if s["pattern"] == "cap":
            return f"N = {s['samples']:g}, cap {s['cap_half_angle_deg']:g} deg"
        return f"N = {s['samples']:g}, {s['pattern']}"

    def entry(r, figure):
        if r["failures"] >= r["trials"]:
            return "fails"
        value = r[figure] if figure == "heading_rms_deg" else 100.0 * r[figure] / field
        failed = f" ({int(r['failures'])}/{int(r['trials'])} fail)" if r["failures"] else ""
        return f"{value:.3g}{failed}"

    def grid_table(sigma, figure):
        names = solvers_of(rows)
        lines = ["| cell | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
        cells = []
        for r in rows:
            if r["cell"]["noise.sigma"] == sigma and cell_name(r["cell"]) not in cells:
                cells.append(cell_name(r["cell"]))
        for c in cells:
            by = {r["solver"]: r for r in rows if r["cell"]["noise.sigma"] == sigma and cell_name(r["cell"]) == c}
            lines.append(f"| {c} | " + " | ".join(entry(by[n], figure) for n in names) + " |")
        return lines

    def at(solver, pattern, samples, sigma=0.05):
        for r in rows:
            s = r["cell"]["sampling"]
            if (r["solver"] == solver and s["pattern"] == pattern and s["samples"] == samples
                    and r["cell"]["noise.sigma"] == sigma):
                return r
        return None

    def ok(r):
        return r is not None and r["failures"] < r["trials"]

    findings = []
    for n in (1000, 100000):
        best = [at(b, "uniform", n) for b in BEST]
        best = [b for b in best if ok(b)]
        if not best:
            continue
        top = min(best, key=lambda r: r["heading_rms_deg"])
        parts = []
        for f in FIRMWARE:
            r = at(f, "uniform", n)
            parts.append(f"`{f}` fails" if not ok(r) else
                         f"`{f}` {r['heading_rms_deg'] / top['heading_rms_deg']:.3g}x")
        findings.append(f"at N = {n:g} (uniform attitudes, noise 0.1 %) against `{top['solver']}` "
                        f"({top['heading_rms_deg']:.3g} deg RMS heading error): " + ", ".join(parts))
    failing = []
    for f in FIRMWARE:
        cells = [f"{cell_name(r['cell'])}, noise {100 * r['cell']['noise.sigma'] / field:g} %"
                 for r in rows if r["solver"] == f and r["failures"] >= r["trials"]]
        some = [f"{cell_name(r['cell'])}, noise {100 * r['cell']['noise.sigma'] / field:g} % "
                f"({int(r['failures'])} of {int(r['trials'])})"
                for r in rows if r["solver"] == f and 0 < r["failures"] < r["trials"]]
        failing.append(f"`{f}`: " + ("fails every trial on " + "; ".join(cells) if cells else "never fails every trial")
                       + ("; fails some trials on " + "; ".join(some) if some else ""))
    embedded = []
    for label, n in (("als float", 1000), ("als float", 100000), ("als buffer 650", 1000), ("als buffer 650", 100000)):
        r, base = at(label, "uniform", n), at("als", "uniform", n)
        if ok(r) and ok(base):
            embedded.append(f"`{label}` at N = {n:g}: {r['heading_rms_deg'] / base['heading_rms_deg']:.3g}x the heading "
                            f"error of `als` in double on every sample")
    uniform = [r for r in rows if r["cell"]["sampling"]["pattern"] == "uniform" and r["cell"]["noise.sigma"] == 0.05]
    plot = error_plot(uniform, lambda cell: cell["sampling"]["samples"], "heading_rms_deg", "samples N (uniform attitudes)",
                      "RMS level-heading error (deg)", "firmware_heading", skip=())
    out += ["## What firmware ships against the best", "",
            "ArduPilot's `CompassCalibrator`, PX4's `lm_fit` with its checks and MotionCal's `magcal`, each emulated "
            "in its own arithmetic with its own buffer and sample selection (`docs/firmware-*.md`), on the same "
            "recordings as MagBench's batch fits (`bench/experiments/firmware.json`: the default scenario, field "
            "50 uT). Figures computed from this run:", "",
            *[f"- Heading error {x}." for x in findings],
            *[f"- Where it fails: {x}." for x in failing],
            *[f"- Embedded constraints: {x}." for x in embedded], "",
            f"![heading error against N]({plot})", "",
            "RMS level-heading error (degrees), noise 0.1 % of the field (`fails`: every trial failed):", "",
            *grid_table(0.05, "heading_rms_deg"), "",
            "RMS offset error (% of the field), noise 0.1 %:", "",
            *grid_table(0.05, "offset_rms"), "",
            "RMS level-heading error (degrees), noise 1 %:", "",
            *grid_table(0.5, "heading_rms_deg"), ""]

# --- The recordings in tests/data/ as the benchmark (bench/experiments/recordings.json, docs/recordings.md).
rec_path = results / "recordings" / "results.json"
if rec_path.exists():
    rec = json.loads(rec_path.read_text())
    ranking, rec_rows = rec["ranking"], rec["rows"]
    names = rec["recordings"]
    by = {(r["recording"], r["solver"]): r for r in rec_rows}

    def spread_cell(r):
        if r is None:
            return "-"
        if r["failures"] >= r["folds"]:
            return "fails"
        text = f"{100 * r['heldout_spread']:.3g} ({r['rank']:g})"
        return text + (f", {r['failures']}/{r['folds']} fail" if r["failures"] else "")

    lines = ["| solver | median rank | worst ratio to the best (on) | " + " | ".join(names) + " |",
             "|---|---|---|" + "---|" * len(names)]
    for s_ in ranking:
        worst = "fails" if s_["worst_ratio"] is None else f"{s_['worst_ratio']:.3f}"
        lines.append(f"| {s_['solver']} | {s_['median_rank']:g} | {worst} ({s_['worst_recording']}) | "
                     + " | ".join(spread_cell(by.get((n, s_["solver"]))) for n in names) + " |")
    findings = []
    never_far = [s_ for s_ in ranking if s_["worst_ratio"] is not None and s_["worst_ratio"] <= 1.01]
    top = ranking[0]
    findings.append(f"best median rank: `{top['solver']}` ({top['median_rank']:g} over {top['recordings']} recordings, "
                    f"worst ratio to the best "
                    f"{'fails' if top['worst_ratio'] is None else format(top['worst_ratio'], '.3f')} on "
                    f"{top['worst_recording']})")
    findings.append("never more than 1 % above the best on any recording: "
                    + (", ".join(f"`{s_['solver']}` ({s_['worst_ratio']:.4f})" for s_ in never_far) if never_far
                       else "no solver"))
    failing = [s_ for s_ in ranking if s_["failures"]]
    findings.append("failed folds: " + (", ".join(f"`{s_['solver']}` {s_['failures']}" for s_ in failing)
                                        if failing else "none (every solver converged on every fold)"))
    worst = max((s_ for s_ in ranking if s_["worst_ratio"] is not None), key=lambda s_: s_["worst_ratio"], default=None)
    if worst is not None:
        findings.append(f"farthest from the best: `{worst['solver']}`, {worst['worst_ratio']:.3g}x on "
                        f"{worst['worst_recording']}")
    dips = [r for r in rec_rows if r["dip_spread_deg"] is not None and r["failures"] == 0]
    for n in names:
        on = [r for r in dips if r["recording"] == n]
        if on:
            lo, hi = min(on, key=lambda r: r["dip_spread_deg"]), max(on, key=lambda r: r["dip_spread_deg"])
            findings.append(f"held-out dip spread on {n} (accelerometer): {lo['dip_spread_deg']:.3g} deg "
                            f"(`{lo['solver']}`) to {hi['dip_spread_deg']:.3g} deg (`{hi['solver']}`)")
    out += ["## Real recordings as the benchmark", "",
            f"Every in-process batch solver on the {len(names)} public recordings of `tests/data/` "
            "(`tests/data/PROVENANCE.md`; `bench/experiments/recordings.json`), scored without a truth by "
            f"{rec['folds']}-fold interleaved cross-validation (`docs/recordings.md`): the held-out spread "
            "std/mean of the corrected magnitude, in % (rank on the recording in brackets). Computed from this run:", "",
            *[f"- {x}." for x in findings], "", *lines, ""]
    it = next((s_ for s_ in ranking if s_["solver"] == "iterative"), None)
    sphere = {r["recording"]: r for r in rec_rows if r["solver"] == "sphere" and r["failures"] == 0}
    if it is not None and it["worst_ratio"] is not None and sphere:
        gains = [sphere[n]["heldout_spread"] / by[(n, "iterative")]["heldout_spread"] for n in names
                 if n in sphere and (n, "iterative") in by and by[(n, "iterative")]["failures"] == 0]
        verdicts.append((
            "Real recordings: hard and soft iron removed on data the fit did not see (claim 2)",
            f"On the {len(names)} recordings of `tests/data/` the iteration's held-out magnitude spread is within "
            f"{100 * (it['worst_ratio'] - 1):.2g} % of the best solver's on every one (median rank "
            f"{it['median_rank']:g} of {len(ranking)}), and {min(gains):.3g}-{max(gains):.3g}x smaller than the "
            "hard-iron-only sphere's",
            "REPORT section \"Real recordings as the benchmark\""))
# --- The body frame: the heading a product sees with and without alignment to the accelerometer.
rows = load("alignment")
if rows and "body_heading_rms_deg" in rows[0]:
    def misalignment_angle(rpy):
        """The angle (deg) of M = Rz(yaw) Ry(pitch) Rx(roll), the simulator's imu.misalignment_deg."""
        r, p, y = (math.radians(v) for v in rpy)
        cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
        trace = cy * cp + (sy * sp * sr + cy * cr) + cp * cr
        return math.degrees(math.acos(max(-1.0, min(1.0, (trace - 1.0) / 2.0))))

    def coverage(cell):
        s = cell["sampling"]
        return "tumble" if s["pattern"] == "tumble" else f"yaw_tilt +-{s.get('tilt_wobble_deg', 0):g} deg"

    def body_cell(r):
        return (coverage(r["cell"]), misalignment_angle(r["cell"]["imu.misalignment_deg"]), r["cell"]["imu.accel_noise"])

    def pick(solver, cover, angle, accel):
        for r in rows:
            c = body_cell(r)
            if r["solver"] == solver and c[0] == cover and abs(c[1] - angle) < 1e-9 and c[2] == accel:
                return r
        return None

    def times(x):
        return f"{x:.0f}x" if x >= 100 else f"{x:.3g}x"

    experiment = pathlib.Path(__file__).resolve().parent.parent / "bench" / "experiments" / "alignment.json"
    skew = json.loads(experiment.read_text())["scenario"]["sensor"].get("nonorthogonality_deg", [0, 0, 0])
    SOLVERS = solvers_of(rows)
    covers = list(dict.fromkeys(body_cell(r)[0] for r in rows))
    angles = sorted(set(body_cell(r)[1] for r in rows))
    accels = sorted(set(body_cell(r)[2] for r in rows))
    lead = SOLVERS[0]
    findings = []
    quiet = accels[0]
    for cover in covers:
        parts = []
        for angle in angles:
            r = pick(lead, cover, angle, quiet)
            if r is None or r["failures"] >= r["trials"]:
                continue
            failed = (f", alignment refused in {int(r['alignment_failures'])} of {int(r['trials'] - r['failures'])}"
                      if r["alignment_failures"] else "")
            parts.append(f"mount {angle:.1f} deg: {r['unaligned_heading_rms_deg']:.3g} deg without alignment, "
                         f"{r['body_heading_rms_deg']:.3g} deg aligned (rotation error {r['body_rotation_rms_deg']:.3g} deg"
                         f"{failed})")
        if parts:
            findings.append(f"{cover}, `{lead}`, accelerometer noise {quiet:g} m/s^2: " + "; ".join(parts))
    # Where alignment pays: the largest mount with the quiet accelerometer, per coverage; where it does not.
    verdict = []
    for cover in covers:
        big = pick(lead, cover, angles[-1], quiet)
        if big and big["failures"] < big["trials"] and big["body_heading_rms_deg"] > 0:
            verdict.append(f"{cover}: a {angles[-1]:.0f}-degree mount costs {big['unaligned_heading_rms_deg']:.3g} deg of "
                           f"heading without alignment and {big['body_heading_rms_deg']:.3g} deg with it "
                           f"({times(big['unaligned_heading_rms_deg'] / big['body_heading_rms_deg'])} less)")
    no_gain = [f"{body_cell(r)[0]}, mount {body_cell(r)[1]:.1f} deg, accelerometer noise {body_cell(r)[2]:g} m/s^2 "
               f"({r['body_heading_rms_deg']:.3g} deg aligned against {r['unaligned_heading_rms_deg']:.3g} deg)"
               for r in rows if r["failures"] < r["trials"] and r["alignment_failures"] < r["trials"] - r["failures"]
               and r["body_heading_rms_deg"] >= 0.9 * r["unaligned_heading_rms_deg"]]
    verdict.append("alignment gains less than 10 % of the heading error in: " + "; ".join(no_gain) if no_gain
                   else "alignment takes at least 10 % off the heading error in every cell")
    noisy = []
    for cover in covers:
        a, b = pick(lead, cover, angles[-1], accels[0]), pick(lead, cover, angles[-1], accels[-1])
        if a and b and a["body_rotation_rms_deg"] > 0:
            noisy.append(f"{cover}: accelerometer noise {accels[0]:g} -> {accels[-1]:g} m/s^2 takes the rotation error "
                         f"from {a['body_rotation_rms_deg']:.3g} to {b['body_rotation_rms_deg']:.3g} deg "
                         f"({b['body_rotation_rms_deg'] / a['body_rotation_rms_deg']:.3g}x)")

    def body_table():
        lines = ["| coverage | mount (deg) | accel noise (m/s^2) | "
                 + " | ".join(f"{s}: heading unaligned / aligned (deg), rotation error (deg)" for s in SOLVERS) + " |",
                 "|---|---|---|" + "---|" * len(SOLVERS)]
        for cover in covers:
            for angle in angles:
                for accel in accels:
                    entries = []
                    for s in SOLVERS:
                        r = pick(s, cover, angle, accel)
                        if r is None or r["failures"] >= r["trials"]:
                            entries.append("fails")
                            continue
                        aligned = (f"{r['body_heading_rms_deg']:.3g}, {r['body_rotation_rms_deg']:.3g}"
                                   if r["alignment_failures"] < r["trials"] - r["failures"] else "refused")
                        entries.append(f"{r['unaligned_heading_rms_deg']:.3g} / {aligned}")
                    lines.append(f"| {cover} | {angle:.1f} | {accel:g} | " + " | ".join(entries) + " |")
        return lines

    out += ["## The body frame: heading error with and without alignment to the accelerometer", "",
            "A magnitude-only fit leaves the mount of the magnetometer on the board free, and a product's compass "
            "gets no best-fit rotation: every degree of mount is up to a degree of heading. "
            "`bench/experiments/alignment.json`: 3000 samples at 50 Hz, noise 0.1 % of the field, each converged fit "
            "scored in the body frame (a level compass, no rotation fitted) as `calibrate` ships it without "
            "`--accel` (the symmetric form) and aligned to the accelerometer (`calibrate --accel`, "
            "`docs/alignment.md`). The sensor's axes are non-orthogonal ("
            + ", ".join(f"{v:g}" for v in skew) + " degrees), which the symmetric "
            "form turns into a rotation: so even a magnetometer mounted square to the accelerometer has a heading "
            "error without alignment (with orthogonal axes it vanishes). Figures computed from this run:", "",
            *[f"- {x}." for x in findings],
            *[f"- Verdict, {x}." for x in verdict],
            *[f"- Accelerometer noise, {x}." for x in noisy], "",
            "RMS level-heading error without / with alignment and the RMS rotation error of the aligned fit:", "",
            *body_table(), ""]
# --- Online calibration under drift (bench/experiments/online.json, compare/online.cpp).
online_path = results / "online" / "results.json"
if online_path.exists():
    online = json.loads(online_path.read_text())
    orows = online["rows"]

    def orow(drift, estimator):
        return next((r for r in orows if r["drift"] == drift and r["estimator"] == estimator), None)

    def pct(r, key="final_offset_rms"):
        return float("nan") if r is None or r[key] is None else 100.0 * r[key]

    drifts = []
    for r in orows:
        if r["drift"] not in drifts:
            drifts.append(r["drift"])
    fig, axes = plt.subplots(1, len(drifts), figsize=(4.2 * len(drifts), 3.8), sharey=True, squeeze=False)
    rate_hz = 50.0  # the tumble scenario's
    for ax, drift in zip(axes[0], drifts):
        for k, series_ in enumerate(s_ for s_ in online["timeline"] if s_["drift"] == drift):
            xs = [n / rate_hz for n, v in zip(series_["sample"], series_["offset_rms"]) if v is not None]
            ys = [100.0 * v for v in series_["offset_rms"] if v is not None]
            ax.semilogy(xs, ys, **style(k), markevery=8, label=series_["estimator"])
        for k, r in enumerate(r for r in orows if r["drift"] == drift and r["kind"] == "batch"):
            if r["final_offset_rms"] is not None:
                ax.axhline(100.0 * r["final_offset_rms"], color=f"C{k + 4}", ls=":", lw=1, label=f"batch {r['estimator']} (end)")
        ax.set_title(drift)
        ax.set_xlabel("time (s)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("RMS offset error (% of the field)")
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    plot = save(fig, "online_offset_error")

    verdicts_online = []
    forgetting, filtered, plain = "track als h=250", "track als h=250 ramp", "track als"
    ramp_f, ramp_k, ramp_b = pct(orow("ramp", forgetting)), pct(orow("ramp", filtered)), pct(orow("ramp", "als"))
    verdicts_online.append(f"Ramp of 40 %: the last sample's offset error is {ramp_f:.3g} % of the field with a half-life "
                           f"of 250 samples (target 2.5 %: {'met' if ramp_f <= 2.5 else 'not met'}), {ramp_k:.3g} % with the "
                           f"ramp Kalman filter ({'better' if ramp_k < ramp_f else 'not better'} than forgetting, "
                           f"{ramp_f / ramp_k:.2g}x), against {ramp_b:.3g} % for batch `als` on the whole recording")
    step_f, step_k = pct(orow("step", forgetting)), pct(orow("step", filtered))
    verdicts_online.append(f"Step of 30 % at mid-recording: {step_f:.3g} % at the end with the half-life "
                           f"(target 0.2 %: {'met' if step_f <= 0.2 else 'not met'}), {step_k:.3g} % with the filter")
    steady_t, steady_b = pct(orow("steady", plain)), pct(orow("steady", "als"))
    verdicts_online.append(f"No drift, default settings (no forgetting): {steady_t:.3g} % against batch `als`'s "
                           f"{steady_b:.3g} % ({steady_t / steady_b:.3g}x; target within 3x: "
                           f"{'met' if steady_t <= 3 * steady_b else 'not met'})")
    steady_f = pct(orow("steady", forgetting))
    verdicts_online.append(f"The price of forgetting without drift: {steady_f:.3g} % with the half-life of 250 samples "
                           f"({steady_f / steady_b:.3g}x the batch error)")
    out += ["## Online calibration under drift", "",
            "`magbench track` (`docs/online.md`): the moments updated per sample with exponential forgetting and "
            "solved every 100 samples, and the ramp Kalman filter on the offset; batch solvers on the whole recording "
            "beside them (dotted: their error at the last sample). `bench/experiments/online.json`: the drift "
            f"experiment's tumble, 50 Hz, {online['samples']} samples, noise 0.1 % of the field; errors against the "
            "offset at that sample, RMS over the trials. Verdicts computed from this run:", "",
            *[f"- {v}." for v in verdicts_online], "",
            f"![offset error against time]({plot})", "",
            table("online"), ""]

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

claims = ["## The paper's claims, measured", "",
          "Each claim of Wang et al. (`docs/PAPER.md`: (1) compensates 3-D errors, (2) removes nearby hard and soft "
          "iron, (3) fewest parameters from as few measurements as possible, so faster, (4) no particular initial "
          "value), the verdict computed from this run's measurements, and the figure behind it. Timings vary from "
          "run to run: the numbers marked (this run) are this run's.", "",
          "| claim | verdict (measured) | figure |", "|---|---|---|"]
def linked(figure):
    """`plots/x.png` -> a Markdown link to it (the report sits beside plots/)."""
    return re.sub(r"`(plots/[^`]+\.png)`", r"[\1](\1)", figure)


claims += [f"| {c} | {v} | {linked(f)} |" for c, v, f in verdicts]
out[header_length:header_length] = claims + [""]
(results / "REPORT.md").write_text("\n".join(out) + "\n")
