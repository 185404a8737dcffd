#!/usr/bin/env bash
# Peer speed comparison (not part of CI): LIGGGHTS on the paper hopper scene on 1 and 2 MPI
# ranks, then `hopper bench` on the same scene and machine, and the ratio of particle-steps/s.
#
#   bench/peers/run.sh                     # defaults: 7,700 grains, 20,000 timed steps per run
#   PREPARE=200000 STEPS=50000 bench/peers/run.sh   # longer preparation / timing
#   RANKS="1 2" THREADS="1 2" OUT=out/peers bench/peers/run.sh
#
# Needs the Debian packages liggghts and openmpi-bin (skipped with a message when absent) and,
# for the hopperflow side, build/apps/hopper with `hopper bench --scene ... --json OUT.json`
# (HOPPER=path overrides). Prints one line per run:
#   liggghts ranks=2 grains=7700 steps=20000 loop_s=9.1 particle_steps_per_s=1.69e+07
# and writes the logs and a summary (summary.txt) under $OUT.
#
# Procedure: a triangular lattice of nearly touching grains is run once for PREPARE steps
# (0.06 s: the pile settles on the baffles and the outlet discharges) on the first rank count;
# its final state (positions, velocities, spins) is the start of every timed run, which first
# runs WARMUP = 1000 untimed steps (rebuilding the contact history) and then STEPS timed steps.
# Delete $OUT/hopper_paper_dense.data to redo the preparation.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../.." && pwd)"
OUT="${OUT:-$ROOT/out/peers}"
GRAINS="${GRAINS:-7700}"
WARMUP="${WARMUP:-1000}"
STEPS="${STEPS:-20000}"
RANKS="${RANKS:-1 2}"
THREADS="${THREADS:-1 2}"
HOPPER="${HOPPER:-$ROOT/build/apps/hopper}"
SCENE="${SCENE:-$ROOT/data_samples/scenes/paper.toml}"

mkdir -p "$OUT"
SUMMARY="$OUT/summary.txt"
: >"$SUMMARY"
say() { echo "$*" | tee -a "$SUMMARY"; }

say "# machine: $(uname -srm); $(nproc) cores; $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //'); load before: $(cut -d' ' -f1-3 /proc/loadavg)"
say "# date: $(date -u +%Y-%m-%dT%H:%M:%SZ); grains=$GRAINS warmup=$WARMUP steps=$STEPS"

# --- grains: a triangular lattice of nearly touching grains (spacing 2.002 mm, 38 per row, the
# first row on the baffles, a seeded x jitter of +-1 um), and the baffle mesh. ------------------
LATTICE="$OUT/hopper_paper_lattice.data"
DENSE="$OUT/hopper_paper_dense.data"
STL="$OUT/baffles.stl"
PREPARE="${PREPARE:-60000}"    # steps from the lattice to the dense, discharging state (0.06 s)
awk -v n="$GRAINS" 'BEGIN {
  s = 2.002e-3; h = s * sqrt(3) / 2; y0 = 25.0e-3 + 1.001e-3; per_row = 38; srand(20261212);
  printf "LIGGGHTS data file: paper hopper scene, %d grains of 2 mm steel on a lattice\n\n", n;
  printf "%d atoms\n1 atom types\n\n", n;
  printf "-0.001 0.079 xlo xhi\n0.0 0.45 ylo yhi\n-0.0011 0.0011 zlo zhi\n\nAtoms\n\n";
  for (i = 0; i < n; ++i) {
    row = int(i / per_row); k = i % per_row;
    x = (row % 2 == 0 ? 1.001e-3 : 2.002e-3) + k * s + (rand() - 0.5) * 2e-6;
    y = y0 + row * h;
    printf "%d 1 0.002 7800 %.9g %.9g 0\n", i + 1, x, y;
  }
}' >"$LATTICE"
top_mm=$(awk -v n="$GRAINS" 'BEGIN { printf "%.0f", 26.0 + int((n - 1) / 38) * 2.002 * sqrt(3) / 2 }')
if [ "$top_mm" -ge 440 ]; then echo "run.sh: $GRAINS grains do not fit below the top (lattice top ${top_mm} mm)" >&2; exit 2; fi
# Two flat rectangles at y = 25 mm: x in [0, 30] mm and [48, 78] mm, z in [-1, 1] mm.
awk 'function quad(x0, x1) {
  printf "facet normal 0 1 0\n outer loop\n  vertex %g 0.025 -0.001\n  vertex %g 0.025 0.001\n  vertex %g 0.025 0.001\n endloop\nendfacet\n", x0, x0, x1;
  printf "facet normal 0 1 0\n outer loop\n  vertex %g 0.025 -0.001\n  vertex %g 0.025 0.001\n  vertex %g 0.025 -0.001\n endloop\nendfacet\n", x0, x1, x1;
}
BEGIN { print "solid baffles"; quad(0.0, 0.030); quad(0.048, 0.078); print "endsolid baffles" }' >"$STL"

# Last frame of a LIGGGHTS custom dump (id x y z vx vy vz wx wy wz) -> a data file with velocities.
dump_to_data() {
  awk '/^ITEM: ATOMS/ { n = 0; inatoms = 1; next } /^ITEM:/ { inatoms = 0; next }
       inatoms { ++n; line[n] = $0 }
       END {
         printf "LIGGGHTS data file: paper hopper scene, dense flowing state\n\n%d atoms\n1 atom types\n\n", n;
         printf "-0.001 0.079 xlo xhi\n0.0 0.45 ylo yhi\n-0.0011 0.0011 zlo zhi\n\nAtoms\n\n";
         for (i = 1; i <= n; ++i) { split(line[i], a, " "); printf "%s 1 0.002 7800 %s %s %s\n", a[1], a[2], a[3], a[4] }
         printf "\nVelocities\n\n";
         for (i = 1; i <= n; ++i) { split(line[i], a, " "); printf "%s %s %s %s %s %s %s\n", a[1], a[5], a[6], a[7], a[8], a[9], a[10] }
       }' "$1" >"$2"
}

# --- LIGGGHTS ------------------------------------------------------------------------------
LIGGGHTS_BIN="$(command -v liggghts || command -v lmp_auto || command -v lmp_mpi || true)"
declare -A LIGGGHTS_RATE=() LIGGGHTS_CPU_RATE=()

# run_liggghts NAME RANKS DATA WARMUP STEPS: runs the deck, leaves NAME.log / NAME.stdout /
# NAME.dump in $OUT and sets LOOP_S and ATOMS from the "Loop time" line of the timed run.
run_liggghts() {
  local name=$1 np=$2 data=$3 warm=$4 steps=$5
  local log="$OUT/$name.log"
  local cmd=("$LIGGGHTS_BIN" -in "$HERE/hopper_paper.liggghts" -log "$log" -echo none
             -var datafile "$data" -var baffles "$STL" -var warmup "$warm" -var steps "$steps"
             -var dumpfile "$OUT/$name.dump")
  if command -v mpirun >/dev/null; then
    # Yield when idle: on a shared machine busy-polling ranks otherwise collapse when another
    # process takes a core (measured here: 2 ranks 10x slower than 1 under a load of 8).
    local mpi=(mpirun -np "$np" --mca mpi_yield_when_idle 1)
    [ "$(id -u)" = 0 ] && mpi+=(--allow-run-as-root)
    cmd=("${mpi[@]}" "${cmd[@]}")
  elif [ "$np" -gt 1 ]; then
    say "liggghts ranks=$np: mpirun not found (Debian package openmpi-bin); skipped"
    return 1
  fi
  rm -f "$OUT/$name.dump"
  # CPU seconds (user + sys of all ranks) besides the wall clock: on a shared machine the CPU
  # time per step is much less sensitive to other processes than the wall time.
  local status=0 TIMEFORMAT='%U %S'
  { time OMPI_MCA_btl_vader_single_copy_mechanism=none "${cmd[@]}" >"$OUT/$name.stdout" 2>&1 || status=$?; } 2>"$OUT/$name.cpu"
  if [ "$status" != 0 ]; then
    say "liggghts $name: failed (exit $status), see $log and $OUT/$name.stdout"
    return 1
  fi
  local line
  line=$(grep "^Loop time of" "$log" | sed -n 2p)  # warm-up, timed run, run 0 (final dump)
  LOOP_S=$(echo "$line" | awk '{ print $4 }')
  ATOMS=$(echo "$line" | awk '{ print $12 }')
  CPU_S=$(awk '{ printf "%.2f", $1 + $2 }' "$OUT/$name.cpu")
}

if [ -z "$LIGGGHTS_BIN" ]; then
  say "liggghts: not installed (Debian package liggghts); skipped"
else
  # Preparation (once; reused while $DENSE exists): the lattice settles on the baffles and the
  # outlet starts to discharge; its final state starts every timed run.
  if [ ! -s "$DENSE" ]; then
    np_prep=$(echo "$RANKS" | awk '{ print $1 }')
    if run_liggghts liggghts_prepare "$np_prep" "$LATTICE" 1000 "$PREPARE"; then
      dump_to_data "$OUT/liggghts_prepare.dump" "$DENSE"
      say "liggghts prepare: ranks=$np_prep steps=$PREPARE particle_steps_per_s=$(awk -v s="$PREPARE" -v n="$ATOMS" -v t="$LOOP_S" 'BEGIN { printf "%.3g", s * n / t }') (from the lattice)"
      grep -A40 "^ *Step" "$OUT/liggghts_prepare.log" | grep -E "^ +[0-9]+ " | tail -n 3 | sed 's/^/#   step atoms ke below zmax zmin contacts_per_grain: /' | tee -a "$SUMMARY"
    fi
  fi
  if [ -s "$DENSE" ]; then
    for np in $RANKS; do
      run_liggghts "liggghts_np$np" "$np" "$DENSE" "$WARMUP" "$STEPS" || continue
      rate=$(awk -v s="$STEPS" -v n="$ATOMS" -v t="$LOOP_S" 'BEGIN { printf "%.3g", s * n / t }')
      coord=$(grep -E "^ +[0-9]+ " "$OUT/liggghts_np$np.log" | tail -n 1 | awk '{ print $NF }')
      LIGGGHTS_RATE[$np]=$rate
      # Per CPU-second of one core, over the whole process (setup, warm-up and timed steps).
      cpu_rate=$(awk -v s="$((STEPS + WARMUP))" -v n="$ATOMS" -v t="$CPU_S" 'BEGIN { printf "%.3g", s * n / t }')
      LIGGGHTS_CPU_RATE[$np]=$cpu_rate
      say "liggghts ranks=$np grains=$ATOMS steps=$STEPS loop_s=$LOOP_S particle_steps_per_s=$rate cpu_s=$CPU_S particle_steps_per_cpu_s=$cpu_rate contacts_per_grain=$coord load_after=$(cut -d' ' -f1 /proc/loadavg)"
    done
  fi
fi

# --- hopperflow -------------------------------------------------------------------------------
best_liggghts=""
for np in "${!LIGGGHTS_RATE[@]}"; do
  r=${LIGGGHTS_RATE[$np]}
  if [ -z "$best_liggghts" ] || awk -v a="$r" -v b="$best_liggghts" 'BEGIN { exit !(a > b) }'; then best_liggghts=$r; fi
done
if [ ! -x "$HOPPER" ]; then
  say "hopper: $HOPPER not built; skipped (cmake --build build --target hopper)"
  exit 0
fi
bench_help=$("$HOPPER" bench --help 2>&1 || true)
if ! grep -q -- "--scene" <<<"$bench_help"; then
  say "hopper: this build's 'hopper bench' has no --scene option; skipped"
  exit 0
fi
force=()
grep -q -- "--force" <<<"$bench_help" && force=(--force)
# Like with like: hopper bench starts from a compact lattice too, so by default it runs as many
# untimed steps as the LIGGGHTS preparation plus warm-up before timing (HOPPER_WARMUP overrides).
warm=()
HOPPER_WARMUP="${HOPPER_WARMUP:-$((PREPARE + WARMUP))}"
grep -q -- "--warmup-steps" <<<"$bench_help" && warm=(--warmup-steps "$HOPPER_WARMUP")
if [ ! -f "$SCENE" ]; then
  say "hopper: scene $SCENE not found; skipped"
  exit 0
fi
for nt in $THREADS; do
  json="$OUT/hopper_t${nt}.json"
  status=0
  TIMEFORMAT='%U %S %R'
  # OpenMP's default wait policy (spin, then sleep) is right on the idle machine this comparison
  # wants; on a shared machine set OMP_WAIT_POLICY=passive (spinning threads collapse there just as
  # busy-polling MPI ranks do; the mpirun above has the ranks yield when idle).
  { time OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-active}" "$HOPPER" --quiet bench --scene "$SCENE" --threads "$nt" --steps "$STEPS" --json "$json" "${force[@]}" "${warm[@]}" \
      >"$OUT/hopper_t${nt}.stdout" 2>&1 || status=$?; } 2>"$OUT/hopper_t${nt}.cpu"
  if [ "$status" != 0 ]; then
    say "hopper threads=$nt: failed (exit $status), see $OUT/hopper_t${nt}.stdout"
    continue
  fi
  rate=$(grep -o '"particle_steps_per_s"[[:space:]]*:[[:space:]]*[0-9.eE+-]*' "$json" | head -n 1 | sed 's/.*://; s/[[:space:]]//g')
  rate=$(awk -v r="$rate" 'BEGIN { printf "%.3g", r }')
  hcoord=$(grep -o '"contacts_per_grain"[[:space:]]*:[[:space:]]*[0-9.eE+-]*' "$json" | head -n 1 | sed 's/.*://; s/[[:space:]]//g')
  hgrains=$(grep -o '"grains"[[:space:]]*:[[:space:]]*[0-9]*' "$json" | head -n 1 | sed 's/.*://; s/[[:space:]]//g')
  line="hopper threads=$nt grains=${hgrains:-?} steps=$STEPS warmup=${warm[1]:-default} particle_steps_per_s=$rate contacts_per_grain=${hcoord:-?} process_cpu_s=$(awk '{ printf "%.2f", $1 + $2 }' "$OUT/hopper_t${nt}.cpu") process_wall_s=$(awk '{ print $3 }' "$OUT/hopper_t${nt}.cpu")"
  if [ -n "${LIGGGHTS_RATE[$nt]:-}" ]; then
    line="$line ratio_vs_liggghts_ranks${nt}=$(awk -v a="$rate" -v b="${LIGGGHTS_RATE[$nt]}" 'BEGIN { printf "%.2f", a / b }')"
  fi
  if [ -n "$best_liggghts" ]; then
    line="$line ratio_vs_best_liggghts=$(awk -v a="$rate" -v b="$best_liggghts" 'BEGIN { printf "%.2f", a / b }')"
  fi
  say "$line load_after=$(cut -d' ' -f1 /proc/loadavg)"
done
