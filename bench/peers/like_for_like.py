#!/usr/bin/python3
"""Like-for-like check of hopperflow against LIGGGHTS from the same start (not part of CI).

    bench/peers/like_for_like.py                       # paper.toml, 1.5 s of flow
    bench/peers/like_for_like.py --scene data_samples/scenes/dt_study.toml --duration-s 0.6 \
        --windows 0.1-0.3,0.3-0.6 --out out/like_for_like/dt_study

1. `hopper sim` runs the scene (its own filling, then the flow) with H5MD frames every
   --frame-interval-s; frame 0 is the pile when the outlet opens.
2. That frame (positions, velocities, spins, diameters) becomes a LIGGGHTS data file; the
   hopper (side walls, baffles, outlet), the material and the time step are taken from the
   scene and from hopper's results.json, and LIGGGHTS runs the same flow time.
3. Both runs are measured by this script, the same way: the net number of grains that crossed
   the outlet line y = H_b downward, C(t), every 10 ms (hopper: series.csv; LIGGGHTS: grains
   below the line plus the wraps through the periodic boundary), Q in each window with its error
   from 10 block means; and the ordered fraction (|psi6| > 0.8 among the grains above the
   outlet line with at least 2 neighbours within 1.2 (r_j + r_k), docs/scene.md "[order]")
   of every frame of both runs. The script's psi6 on hopper's frames is checked against the
   engine's own /order series.

Needs the Debian packages liggghts, openmpi-bin (for --ranks > 1), python3-h5py, python3-numpy,
python3-scipy. The scene must be a hopper with periodic re-entry (LIGGGHTS' box is periodic in
y: a grain that falls through y = 0 re-enters at y = H), no plate friction, and the grain
material also on the walls (only the wall friction may differ). Writes under --out:
hopper/ (the run), liggghts/ (data file, deck, log, frames), summary.json and summary.txt.
Exit 0 when every window agrees within 2 combined standard errors, 1 when one does not,
2 on bad input (a missing program, an unsupported scene).
"""

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib

import h5py
import numpy as np
from scipy.spatial import cKDTree

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))


def fail(message):
    print(f"like_for_like.py: {message}", file=sys.stderr)
    sys.exit(2)


# --- the scene ------------------------------------------------------------------------------

def required(table, section, key, scene):
    if key not in table.get(section, {}):
        fail(f"{scene}: [{section}] {key} is not set; the LIGGGHTS deck needs it explicit")
    return float(table[section][key])


def read_material(scene):
    with open(scene, "rb") as f:
        t = tomllib.load(f)
    if t.get("scene", {}).get("kind") != "hopper":
        fail(f"{scene}: [scene] kind must be \"hopper\"")
    mode = t.get("reinject", {}).get("mode", "periodic")
    if mode != "periodic":
        fail(f"{scene}: [reinject] mode = \"{mode}\"; expected \"periodic\" (LIGGGHTS' periodic box)")
    contact = t.get("contact", {})
    if float(contact.get("plate_friction", 0.0)) != 0.0:
        fail(f"{scene}: [contact] plate_friction = {contact['plate_friction']}; expected 0 (the deck has no plates)")
    for key in ("wall_restitution", "wall_youngs_modulus_Pa", "wall_poisson_ratio"):
        if key in contact or key in t.get("grains", {}):
            fail(f"{scene}: {key} is set; the deck gives the walls the grain material (only wall_friction may differ)")
    if float(contact.get("rolling_friction", 0.0)) != 0.0:
        fail(f"{scene}: [contact] rolling_friction is set; the deck has none")
    m = {
        "E": required(t, "grains", "youngs_modulus_Pa", scene),
        "nu": required(t, "grains", "poisson_ratio", scene),
        "rho": required(t, "grains", "density_kg_m3", scene),
        "mu": required(t, "contact", "friction", scene),
        "mu_w": required(t, "contact", "wall_friction", scene),
        "e": required(t, "contact", "restitution", scene),
    }
    return m


def scene_with(scene_text, section, key, value):
    """The scene's text with `key = value` in [section] (replaced, or added to the table)."""
    lines = scene_text.splitlines()
    start = next((i for i, l in enumerate(lines) if l.strip() == f"[{section}]"), None)
    if start is None:
        return scene_text.rstrip("\n") + f"\n\n[{section}]\n{key} = {value}\n"
    end = next((i for i in range(start + 1, len(lines)) if lines[i].lstrip().startswith("[")), len(lines))
    for i in range(start + 1, end):
        if re.match(rf"\s*{re.escape(key)}\s*=", lines[i]):
            lines[i] = f"{key} = {value}"
            return "\n".join(lines) + "\n"
    lines.insert(start + 1, f"{key} = {value}")
    return "\n".join(lines) + "\n"


# --- the two runs ---------------------------------------------------------------------------

def run_hopper(args, out):
    with open(args.scene) as f:
        text = f.read()
    text = scene_with(text, "time", "trajectory_interval_s", repr(args.frame_interval_s))
    text = scene_with(text, "order", "interval_s", repr(args.frame_interval_s))
    if args.seed is not None:
        text = scene_with(text, "run", "seed", str(args.seed))
    os.makedirs(out, exist_ok=True)
    scene = os.path.join(out, "scene.toml")
    with open(scene, "w") as f:
        f.write(text)
    run = os.path.join(out, "run")
    cmd = [args.hopper, "--quiet", "sim", scene, "--out", run, "--force",
           "--threads", str(args.threads), "--duration-s", repr(args.duration_s)]
    print("hopper:", " ".join(cmd), flush=True)
    t0 = time.time()
    cpu0 = os.times()
    subprocess.run(cmd, check=True)
    cpu1 = os.times()
    return run, time.time() - t0, (cpu1.children_user - cpu0.children_user) + (cpu1.children_system - cpu0.children_system)


def write_start(run, geometry, material, out):
    """Frame 0 of hopper's trajectory (the pile at opening) as a LIGGGHTS data file."""
    with h5py.File(os.path.join(run, "trajectory.h5"), "r") as f:
        p = f["/particles/all"]
        t0 = float(p["position/time"][0])
        if abs(t0) > 1e-12:
            fail(f"{run}/trajectory.h5: the first frame is at t = {t0} s; expected 0 (the opening)")
        pos = p["position/value"][0]
        vel = p["velocity/value"][0]
        spin = p["angular_velocity/value"][0]
        radius = p["radius"][:]
    W = geometry["width_mm"] * 1e-3
    H = geometry["height_mm"] * 1e-3
    r_max = float(radius.max())
    data = os.path.join(out, "start.data")
    with open(data, "w") as f:
        f.write(f"LIGGGHTS data file: hopperflow's pile at the opening ({run})\n\n")
        f.write(f"{len(radius)} atoms\n2 atom types\n\n")
        f.write(f"{-r_max:.9g} {W + r_max:.9g} xlo xhi\n0.0 {H:.9g} ylo yhi\n"
                f"{-1.1 * r_max:.9g} {1.1 * r_max:.9g} zlo zhi\n\nAtoms\n\n")
        for k in range(len(radius)):
            f.write(f"{k + 1} 1 {2 * radius[k]:.9g} {material['rho']:.9g} {pos[k, 0]:.12g} {pos[k, 1]:.12g} 0\n")
        f.write("\nVelocities\n\n")
        for k in range(len(radius)):
            f.write(f"{k + 1} {vel[k, 0]:.12g} {vel[k, 1]:.12g} 0 0 0 {spin[k]:.12g}\n")
    return data, len(radius), r_max


def write_baffles(geometry, r_max, out):
    """The two baffles as flat rectangles of a triangle mesh at y = H_b (the outlet edges are
    mesh edges), z across the grain layer."""
    W = geometry["width_mm"] * 1e-3
    WB = geometry["baffle_length_mm"] * 1e-3
    Hb = geometry["baffle_height_mm"] * 1e-3
    z = 1.05 * r_max
    stl = os.path.join(out, "baffles.stl")
    with open(stl, "w") as f:
        f.write("solid baffles\n")
        for x0, x1 in ((0.0, WB), (W - WB, W)):
            for a, b, c in (((x0, -z), (x0, z), (x1, z)), ((x0, -z), (x1, z), (x1, -z))):
                f.write("facet normal 0 1 0\n outer loop\n")
                for x, zz in (a, b, c):
                    f.write(f"  vertex {x:.9g} {Hb:.9g} {zz:.9g}\n")
                f.write(" endloop\nendfacet\n")
        f.write("endsolid baffles\n")
    return stl


DECK = """# Written by bench/peers/like_for_like.py: hopperflow's scene in LIGGGHTS from hopperflow's pile
# at the opening. Type 1 = grains, type 2 = walls and baffles (the grain material, wall friction).
units           si
atom_style      granular
atom_modify     map array
boundary        f p f
newton          off
communicate     single vel yes
processors      * 1 1
read_data       {data}
neighbor        {skin:.9g} bin
neigh_modify    delay 0
hard_particles  yes
fix             m1 all property/global youngsModulus peratomtype {E:.9g} {E:.9g}
fix             m2 all property/global poissonsRatio peratomtype {nu:.9g} {nu:.9g}
fix             m3 all property/global coefficientRestitution peratomtypepair 2 {e:.9g} {e:.9g} {e:.9g} {e:.9g}
fix             m4 all property/global coefficientFriction peratomtypepair 2 {mu:.9g} {mu_w:.9g} {mu_w:.9g} {mu_w:.9g}
pair_style      gran model hertz tangential history
pair_coeff      * *
timestep        {dt:.9g}
fix             gravi all gravity {g:.12g} vector 0.0 -1.0 0.0
fix             wleft all wall/gran model hertz tangential history primitive type 2 xplane 0.0
fix             wright all wall/gran model hertz tangential history primitive type 2 xplane {W:.9g}
fix             baffles all mesh/surface file {stl} type 2
fix             wbaffles all wall/gran model hertz tangential history mesh n_meshes 1 meshes baffles
fix             integr all nve/sphere
fix             plane all setforce NULL NULL 0.0
# C(t) = grains below the outlet line + wraps through y = 0 (image flag iy falls by one each).
region          below block INF INF INF {Hb:.9g} INF INF units box
variable        nbelow equal count(all,below)
compute         img all property/atom iy
compute         iysum all reduce sum c_img
variable        wraps equal -c_iysum
variable        time equal step*dt
thermo_style    custom step v_time v_nbelow v_wraps ke
thermo          {sample_steps}
thermo_modify   lost ignore norm no flush yes
dump            frames all custom {frame_steps} {frames} id x y vx vy
dump_modify     frames sort id
run             {steps}
"""


def run_liggghts(args, material, geometry, dt, data, stl, r_max, out):
    liggghts = shutil.which(args.liggghts)
    if liggghts is None:
        fail(f"{args.liggghts} not found (Debian package liggghts)")
    steps = int(round(args.duration_s / dt))
    sample_steps = int(round(0.01 / dt))
    frame_steps = int(round(args.frame_interval_s / dt))
    deck = os.path.join(out, "in.like_for_like")
    frames = os.path.join(out, "frames.dump")
    with open(deck, "w") as f:
        f.write(DECK.format(data=data, skin=0.4 * r_max, dt=dt, g=geometry["gravity_m_s2"],
                            W=geometry["width_mm"] * 1e-3, Hb=geometry["baffle_height_mm"] * 1e-3,
                            stl=stl, sample_steps=sample_steps, frame_steps=frame_steps,
                            frames=frames, steps=steps, **material))
    log = os.path.join(out, "log.liggghts")
    cmd = [liggghts, "-in", deck, "-log", log, "-echo", "none"]
    if args.ranks > 1:
        mpirun = shutil.which("mpirun")
        if mpirun is None:
            fail("mpirun not found (Debian package openmpi-bin); use --ranks 1")
        mpi = [mpirun, "-np", str(args.ranks), "--mca", "mpi_yield_when_idle", "1"]
        if os.getuid() == 0:
            mpi.append("--allow-run-as-root")
        cmd = mpi + cmd
    print("liggghts:", " ".join(cmd), flush=True)
    env = dict(os.environ, OMPI_MCA_btl_vader_single_copy_mechanism="none")
    t0 = time.time()
    cpu0 = os.times()
    with open(os.path.join(out, "stdout.txt"), "w") as so:
        subprocess.run(cmd, check=True, stdout=so, stderr=subprocess.STDOUT, env=env)
    cpu1 = os.times()
    return log, frames, time.time() - t0, (cpu1.children_user - cpu0.children_user) + (cpu1.children_system - cpu0.children_system)


# --- measurements, the same for both --------------------------------------------------------

def hopper_crossings(run):
    t, c = [], []
    with open(os.path.join(run, "series.csv")) as f:
        header = None
        for line in f:
            if line.startswith("#"):
                continue
            cells = line.strip().split(",")
            if header is None:
                header = cells
                it, ic = header.index("time_s"), header.index("cumulative_crossings")
                continue
            t.append(float(cells[it]))
            c.append(float(cells[ic]))
    return np.array(t), np.array(c)


def liggghts_crossings(log):
    t, c = [], []
    n0 = None
    with open(log) as f:
        in_table = False
        for line in f:
            cells = line.split()
            if cells[:4] == ["Step", "time", "nbelow", "wraps"]:  # LIGGGHTS drops the v_
                in_table = True
                continue
            if in_table:
                try:
                    step, time_s, nbelow, wraps = (float(x) for x in cells[:4])
                except (ValueError, IndexError):
                    in_table = False
                    continue
                if n0 is None:
                    n0 = nbelow
                t.append(time_s)
                c.append(nbelow - n0 + wraps)
    if not t:
        fail(f"{log}: no thermo table with the columns Step time nbelow wraps")
    return np.array(t), np.array(c)


def window_rate(t, c, lo, hi, blocks=10):
    """Q over [lo, hi] from C(t), and its error from `blocks` block means."""
    edges = np.linspace(lo, hi, blocks + 1)
    cc = np.interp(edges, t, c)
    if hi > t[-1] + 1e-9:
        return None
    rates = np.diff(cc) / np.diff(edges)
    return {"Q_grains_per_s": float((cc[-1] - cc[0]) / (hi - lo)),
            "Q_se_grains_per_s": float(np.std(rates, ddof=1) / math.sqrt(blocks))}


def ordered_fraction(pos, radius, Hb, factor=1.2, above=0.8):
    tree = cKDTree(pos)
    pairs = tree.query_pairs(factor * 2 * radius.max(), output_type="ndarray")
    j, k = pairs[:, 0], pairs[:, 1]
    d = pos[k] - pos[j]
    keep = np.hypot(d[:, 0], d[:, 1]) < factor * (radius[j] + radius[k])
    j, k, d = j[keep], k[keep], d[keep]
    phase = np.exp(6j * np.arctan2(d[:, 1], d[:, 0]))
    n = len(pos)
    s = np.zeros(n, complex)
    np.add.at(s, j, phase)
    np.add.at(s, k, phase)  # the bond k -> j is at theta + 180 deg: the same exp(6 i theta)
    m = np.zeros(n)
    np.add.at(m, j, 1)
    np.add.at(m, k, 1)
    counted = (pos[:, 1] >= Hb) & (m >= 2)
    psi = np.abs(s[counted] / m[counted])
    return float(np.mean(psi > above)), int(counted.sum())


def hopper_order(run, Hb):
    with h5py.File(os.path.join(run, "trajectory.h5"), "r") as f:
        p = f["/particles/all"]
        times = p["position/time"][:]
        radius = p["radius"][:]
        ours = [ordered_fraction(p["position/value"][i], radius, Hb) for i in range(len(times))]
    with h5py.File(os.path.join(run, "results.h5"), "r") as f:
        et, ef = f["/order/time_s"][:], f["/order/ordered_fraction"][:]
    engine = [float(ef[np.argmin(np.abs(et - t))]) for t in times]
    return [{"t_s": float(t), "ordered_fraction": o[0], "grains": o[1], "engine_ordered_fraction": e}
            for t, o, e in zip(times, ours, engine)]


def liggghts_order(frames, radius, Hb, dt):
    out = []
    with open(frames) as f:
        lines = f.read().splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("ITEM: TIMESTEP"):
            step = int(lines[i + 1])
            n = int(lines[i + 3])
            j = next(k for k in range(i, len(lines)) if lines[k].startswith("ITEM: ATOMS"))
            a = np.array([[float(x) for x in l.split()] for l in lines[j + 1:j + 1 + n]])
            a = a[np.argsort(a[:, 0])]
            pos = a[:, 1:3]
            o = ordered_fraction(pos, radius[a[:, 0].astype(int) - 1], Hb)
            out.append({"t_s": step * dt, "ordered_fraction": o[0], "grains": o[1]})
            i = j + 1 + n
        else:
            i += 1
    return out


# --- main -----------------------------------------------------------------------------------

def parse_windows(text):
    try:
        w = [tuple(float(x) for x in part.split("-")) for part in text.split(",")]
    except ValueError:
        fail(f"--windows {text!r}: expected LO-HI[,LO-HI...] in s")
    for lo, hi in w:
        if not 0 <= lo < hi:
            fail(f"--windows {text!r}: window {lo}-{hi} must have 0 <= lo < hi")
    return w


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default=os.path.join(ROOT, "data_samples/scenes/paper.toml"))
    ap.add_argument("--duration-s", type=float, default=1.5)
    ap.add_argument("--windows", default="0.1-0.5,0.5-1.0,1.0-1.5,0.5-1.5")
    ap.add_argument("--frame-interval-s", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=None, help="the scene's run.seed (default: the scene's own)")
    ap.add_argument("--hopper", default=os.path.join(ROOT, "build/apps/hopper"))
    ap.add_argument("--liggghts", default="liggghts")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--ranks", type=int, default=1)
    ap.add_argument("--out", default=os.path.join(ROOT, "out/like_for_like"))
    ap.add_argument("--analyse-only", action="store_true",
                    help="measure the runs already in --out again (no simulation)")
    args = ap.parse_args()
    windows = parse_windows(args.windows)
    if max(hi for _, hi in windows) > args.duration_s + 1e-9:
        fail(f"--windows {args.windows}: a window ends after --duration-s {args.duration_s}")
    if not os.path.isfile(args.hopper):
        fail(f"--hopper {args.hopper}: not found (build apps/hopper first)")
    if shutil.which(args.liggghts) is None:
        fail(f"{args.liggghts} not found (Debian package liggghts)")
    material = read_material(args.scene)

    lig = os.path.join(args.out, "liggghts")
    if args.analyse_only:
        with open(os.path.join(args.out, "summary.json")) as f:
            old = json.load(f)
        run = os.path.join(args.out, "hopper", "run")
        hopper_wall, hopper_cpu = old["hopperflow"]["wall_s"], old["hopperflow"]["cpu_s"]
        lig_wall, lig_cpu = old["liggghts"]["wall_s"], old["liggghts"]["cpu_s"]
    else:
        run, hopper_wall, hopper_cpu = run_hopper(args, os.path.join(args.out, "hopper"))
    with open(os.path.join(run, "results.json")) as f:
        results = json.load(f)
    geometry, dt = results["geometry"], results["dt_s"]
    Hb = geometry["baffle_height_mm"] * 1e-3
    os.makedirs(lig, exist_ok=True)
    data, n, r_max = write_start(run, geometry, material, lig)
    stl = write_baffles(geometry, r_max, lig)
    log, frames = os.path.join(lig, "log.liggghts"), os.path.join(lig, "frames.dump")
    if not args.analyse_only:
        log, frames, lig_wall, lig_cpu = run_liggghts(args, material, geometry, dt, data, stl, r_max, lig)

    with h5py.File(os.path.join(run, "trajectory.h5"), "r") as f:
        radius = f["/particles/all/radius"][:]
    th, ch = hopper_crossings(run)
    tl, cl = liggghts_crossings(log)
    rows, agree = [], True
    for lo, hi in windows:
        a, b = window_rate(th, ch, lo, hi), window_rate(tl, cl, lo, hi)
        if a is None or b is None:
            fail(f"window {lo}-{hi} s: a run ended before it")
        diff = a["Q_grains_per_s"] - b["Q_grains_per_s"]
        se = math.hypot(a["Q_se_grains_per_s"], b["Q_se_grains_per_s"])
        rows.append({"window_s": [lo, hi], "hopperflow": a, "liggghts": b,
                     "difference_grains_per_s": float(diff), "difference_se_grains_per_s": float(se),
                     "z": float(diff / se) if se > 0 else None})
        agree = agree and bool(abs(diff) <= 2 * se)
    order_h, order_l = hopper_order(run, Hb), liggghts_order(frames, radius, Hb, dt)
    summary = {"scene": os.path.abspath(args.scene), "grains": n, "dt_s": dt, "duration_s": args.duration_s,
               "seed": args.seed, "material": material, "geometry": geometry,
               "hopperflow": {"wall_s": hopper_wall, "cpu_s": hopper_cpu, "threads": args.threads,
                              "status": results.get("status"), "order": order_h},
               "liggghts": {"wall_s": lig_wall, "cpu_s": lig_cpu, "ranks": args.ranks, "order": order_l},
               "windows": rows, "agree_within_2_sigma": agree}
    with open(os.path.join(args.out, "summary.json.tmp"), "w") as f:
        json.dump(summary, f, indent=1)
    os.replace(os.path.join(args.out, "summary.json.tmp"), os.path.join(args.out, "summary.json"))

    text = [f"# {args.scene}: {n} grains, dt = {dt:.3g} s, {args.duration_s} s of flow from hopperflow's pile at the opening",
            f"# hopperflow {args.threads} thread(s): {hopper_wall:.0f} s wall, {hopper_cpu:.0f} CPU-s (with its filling);"
            f" LIGGGHTS {args.ranks} rank(s): {lig_wall:.0f} s wall, {lig_cpu:.0f} CPU-s",
            "| window (s after opening) | hopperflow Q (grains/s) | LIGGGHTS Q (grains/s) | difference | z |",
            "|---|---|---|---|---|"]
    for r in rows:
        a, b = r["hopperflow"], r["liggghts"]
        text.append(f"| {r['window_s'][0]:g}–{r['window_s'][1]:g} | {a['Q_grains_per_s']:.0f} ± {a['Q_se_grains_per_s']:.0f}"
                    f" | {b['Q_grains_per_s']:.0f} ± {b['Q_se_grains_per_s']:.0f}"
                    f" | {r['difference_grains_per_s']:+.0f} ± {r['difference_se_grains_per_s']:.0f} | {r['z'] or 0:+.2f} |")
    text += ["", "| t (s) | ordered fraction, hopperflow (script; engine) | LIGGGHTS |", "|---|---|---|"]
    lig_by_t = {round(o["t_s"], 6): o for o in order_l}
    for o in order_h:
        lo_ = lig_by_t.get(round(o["t_s"], 6))
        text.append(f"| {o['t_s']:.2f} | {o['ordered_fraction']:.3f}; {o['engine_ordered_fraction']:.3f}"
                    f" | {lo_['ordered_fraction']:.3f} |" if lo_ else f"| {o['t_s']:.2f} | {o['ordered_fraction']:.3f} | — |")
    text.append("")
    text.append("every window agrees within 2 combined standard errors" if agree else
                "a window differs by more than 2 combined standard errors")
    with open(os.path.join(args.out, "summary.txt"), "w") as f:
        f.write("\n".join(text) + "\n")
    print("\n".join(text))
    sys.exit(0 if agree else 1)


if __name__ == "__main__":
    main()
