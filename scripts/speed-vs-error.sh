#!/usr/bin/env bash
# Speed-versus-error study of the time step and the neighbour-list skin (docs/speed-vs-error.md).
#
# Runs data_samples/scenes/dt_study.toml (paper material and stiffness, ~1 000 grains, Q ~ 990
# grains/s) at dt = 1e-6 s (the reference of the source study), 2e-6, 3e-6 and 5e-6 s with the
# default skin 0.2 d, and at dt = 2e-6 s with skins 0.1 d and 0.5 d. Every run uses ONE thread,
# under `nice -n 19`, with --allow-unsafe-dt (dt above the engine's bound t_c/40 = 1.27e-6 s is
# the point of the study). A run that fails numerically (exit 3) is reported as such in the table.
#
# Cost: about 50 CPU-s per simulated second at dt = 1e-6 s on one core of the development machine
# (1 018 grains, 2·10⁷ particle-steps per CPU-s); the whole set costs about 3 × that per second
# of --duration-s (1 + 1/2 + 1/3 + 1/5 + 2 × 1/2), e.g. 10 s -> ~26 CPU-minutes.
#
# Usage:
#   scripts/speed-vs-error.sh --hopper build/apps/hopper --out out/speed-vs-error --duration-s 10 --jobs 2
#   scripts/speed-vs-error.sh --out out/speed-vs-error --table-only --force  # rebuild table.md from finished runs
#   scripts/speed-vs-error.sh ... --seeds "12" --cases "dt1e-6 dt2e-6 dt3e-6"   # second realisations
# Outputs under --out: <case>/scene.toml (the scene as run), <case>/run/ (results.json, results.h5,
# series.csv), <case>/cost.txt (user/sys CPU and wall seconds of the whole process, exit status),
# <case>/log.txt (stderr), and table.md (the table, with provenance). Runs with another seed go
# to <case>_seed<N>/. Existing outputs are not overwritten without --force. Needs bash, awk, jq.
#
# The table's Q: net crossings over the COMMON window [--window-start-s, end] (default 1.5 s, after
# every detected warm-up), with σ_Q from batch means over --blocks (8) equal blocks of it. The
# engine's own estimate (MSER warm-up + automated blocking over 10 ms bins) is listed beside it:
# in this scene Q fluctuates on time scales of a second (1-s windows scatter by ~3 %), longer than
# the ~0.3 s the bin blocking can resolve, so the engine's σ_Q is ~2x too small here and its
# drift test can fire; batch means over ~1 s blocks include those fluctuations. Rows with the
# same dt and skin are pooled (inverse-variance weights) and compared with the pooled reference.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
root=$(cd "$here/.." && pwd)
hopper="$root/build/apps/hopper"
out="$root/out/speed-vs-error"
duration_s=10
jobs=1
force=0
table_only=0
scene="$root/data_samples/scenes/dt_study.toml"
seeds=""            # other seeds instead of the scene's own: runs <case>_seed<N>
only=""             # run only these cases (names), default all
window_start_s=1.5  # common steady window [window_start_s, end] of the table's Q
blocks=8            # batch means over this many blocks of the window

usage() { sed -n '2,40p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; }
while (($#)); do
  case "$1" in
    --hopper) hopper=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --duration-s) duration_s=$2; shift 2 ;;
    --jobs) jobs=$2; shift 2 ;;
    --scene) scene=$2; shift 2 ;;
    --seeds) seeds=$2; shift 2 ;;
    --cases) only=$2; shift 2 ;;
    --window-start-s) window_start_s=$2; shift 2 ;;
    --blocks) blocks=$2; shift 2 ;;
    --force) force=1; shift ;;
    --table-only) table_only=1; shift ;;
    -h|--help) usage; exit 0 ;;
    *) echo "speed-vs-error.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done
command -v jq > /dev/null || { echo "speed-vs-error.sh: jq is needed (apt-get install jq)" >&2; exit 2; }
[[ -x "$hopper" ]] || { echo "speed-vs-error.sh: --hopper $hopper is not an executable" >&2; exit 2; }
[[ -f "$scene" ]] || { echo "speed-vs-error.sh: scene $scene does not exist" >&2; exit 2; }
[[ "$jobs" =~ ^[1-9][0-9]*$ ]] || { echo "speed-vs-error.sh: --jobs $jobs is not a positive integer" >&2; exit 2; }

# name dt_s skin_d, the reference first; ordered by cost so that --jobs 2 balances.
cases=(
  "dt1e-6 1e-6 0.2"
  "dt2e-6_skin0.1 2e-6 0.1"
  "dt2e-6 2e-6 0.2"
  "dt2e-6_skin0.5 2e-6 0.5"
  "dt3e-6 3e-6 0.2"
  "dt5e-6 5e-6 0.2"
)

run_case() {
  local name=$1 dt=$2 skin=$3 seed=${4:-}
  local dir="$out/$name"
  [[ -n "$seed" ]] && dir="$out/${name}_seed$seed"
  mkdir -p "$dir"
  if [[ -e "$dir/cost.txt" && $force -eq 0 ]]; then
    echo "speed-vs-error.sh: $dir/cost.txt exists (use --force to run again)" >&2
    return 0
  fi
  # The scene as run: dt_study.toml with its step and a [neighbour] table.
  grep -q '^step_s = ' "$scene" || { echo "speed-vs-error.sh: $scene has no 'step_s = ' line" >&2; return 2; }
  if grep -q '^\[neighbour\]' "$scene"; then
    echo "speed-vs-error.sh: $scene already has a [neighbour] table; remove it (the script sets the skin)" >&2
    return 2
  fi
  local seed_edit=()
  [[ -n "$seed" ]] && seed_edit=(-e "s/^seed = .*/seed = $seed  # speed-vs-error second realisation/")
  { sed -e "s/^step_s = .*/step_s = $dt  # speed-vs-error case $name/" "${seed_edit[@]}" "$scene"
    printf '\n[neighbour]\nskin_d = %s\n' "$skin"; } > "$dir/scene.toml.tmp"
  mv "$dir/scene.toml.tmp" "$dir/scene.toml"
  local force_flag=()
  ((force)) && force_flag=(--force)
  local status=0
  local TIMEFORMAT='%U %S %R'
  { time nice -n 19 "$hopper" --quiet sim "$dir/scene.toml" --out "$dir/run" --threads 1 \
      --duration-s "$duration_s" --allow-unsafe-dt "${force_flag[@]}" > "$dir/stdout.txt" 2> "$dir/log.txt" || status=$?; } \
    2> "$dir/time.txt"
  # The last line is the `time` report (a crash message of bash may precede it).
  read -r user sys wall < <(tail -n 1 "$dir/time.txt")
  printf 'exit_status %s\ncpu_user_s %s\ncpu_sys_s %s\nprocess_wall_s %s\n' "$status" "$user" "$sys" "$wall" > "$dir/cost.txt.tmp"
  mv "$dir/cost.txt.tmp" "$dir/cost.txt"
  echo "speed-vs-error.sh: $name done (exit $status, ${user}s user CPU)" >&2
}

wanted() { [[ -z "$only" || " $only " == *" $1 "* ]]; }
if ((table_only == 0)); then
  mkdir -p "$out"
  # No --seeds: the scene's own seed (runs <case>/); with --seeds: only those (runs <case>_seed<N>/).
  seed_list=("")
  [[ -n "$seeds" ]] && read -r -a seed_list <<< "$seeds"
  for seed in "${seed_list[@]}"; do
    for c in "${cases[@]}"; do
      read -r name dt skin <<< "$c"
      wanted "$name" || continue
      run_case "$name" "$dt" "$skin" "$seed" &
      while (($(jobs -rp | wc -l) >= jobs)); do wait -n || true; done
    done
  done
  wait
fi

# ---- the table ----
table="$out/table.md"
if [[ -e "$table" && $force -eq 0 ]]; then
  echo "speed-vs-error.sh: $table exists (use --force)" >&2
  exit 2
fi

# "Q sigma blocks" over the common window from a run's series.csv (batch means).
window_q() {
  awk -F, -v t0="$window_start_s" -v nb="$blocks" '
    /^#/ || /^time_s/ { next }
    { t[n] = $1; c[n] = $2; n++ }
    END {
      i0 = -1; for (i = 0; i < n; i++) if (t[i] >= t0 - 1e-9) { i0 = i; break }
      if (i0 < 0) { print "nan nan 0"; exit }
      L = int((n - 1 - i0) / nb); if (L < 1) { print "nan nan 0"; exit }
      s = 0; ss = 0
      for (b = 0; b < nb; b++) { a = i0 + b * L; e = a + L; q = (c[e] - c[a]) / (t[e] - t[a]); s += q; ss += q * q }
      m = s / nb; v = (ss - nb * m * m) / (nb - 1); if (v < 0) v = 0
      printf "%.6f %.6f %d\n", m, sqrt(v / nb), nb
    }' "$1"
}

# One line per run: key name dir (key = "dt skin" of the case, to pool realisations).
runs=()
for c in "${cases[@]}"; do
  read -r name dt skin <<< "$c"
  for d in "$out/$name" "$out/${name}"_seed*; do
    [[ -f "$d/run/results.json" && -f "$d/run/series.csv" ]] && runs+=("$name $dt $skin $d")
  done
done
((${#runs[@]})) || { echo "speed-vs-error.sh: no finished runs under $out" >&2; exit 2; }

# Pooled Q: the plain mean of the realisations (equal-length runs), σ = sqrt(Σ σ_i²) / k; per
# case, and per dt over every skin (the skin changes only how often the Verlet list is rebuilt,
# not the forces, so runs at the same dt with other skins are further realisations).
declare -A pool_q pool_s pool_k by_dt
for r in "${runs[@]}"; do
  read -r name dt skin d <<< "$r"
  read -r q sq nb < <(window_q "$d/run/series.csv")
  [[ "$q" == nan ]] && continue
  pool_q[$name]="${pool_q[$name]:-} $q:$sq"
  by_dt[$dt]="${by_dt[$dt]:-} $q:$sq"
done
pool() { tr ' ' '\n' <<< "$1" | awk -F: 'NF == 2 { s += $1; v += $2 * $2; k++ } END { printf "%.6f %.6f %d\n", s / k, sqrt(v) / k, k }'; }
for name in "${!pool_q[@]}"; do
  read -r pq ps pk < <(pool "${pool_q[$name]}")
  pool_q[$name]=$pq pool_s[$name]=$ps pool_k[$name]=$pk
done
q_ref=${pool_q[dt1e-6]:-}
s_ref=${pool_s[dt1e-6]:-}
[[ -n "$q_ref" ]] || { echo "speed-vs-error.sh: the reference case dt1e-6 has no usable run" >&2; exit 2; }
delta() {  # name dt skin q s k
  awk -v n="$1" -v dt="$2" -v sk="$3" -v q="$4" -v s="$5" -v k="$6" -v qr="$q_ref" -v sr="$s_ref" 'BEGIN {
    if (dt == "1e-6" && (sk == "0.2" || sk == "all")) { printf "| %s | %s | %s | %d | %.1f ± %.1f | reference | — |\n", n, dt, sk, k, q, s; exit }
    d = 100 * (q - qr) / qr; ds = 100 * sqrt((s / qr)^2 + (q * sr / qr^2)^2)
    printf "| %s | %s | %s | %d | %.1f ± %.1f | %+.2f ± %.2f | %+.1f |\n", n, dt, sk, k, q, s, d, ds, d / ds }'
}

{
  echo "<!-- generated by scripts/speed-vs-error.sh on $(date -u +%Y-%m-%dT%H:%M:%SZ) -->"
  echo "<!-- hopper: $("$hopper" --version | head -1); scene: $(basename "$scene"); 1 thread each, nice -n 19 -->"
  echo "<!-- window [$window_start_s s, end], $blocks batch-mean blocks; provenance of each run: <dir>/run/results.json -->"
  echo
  echo "| run | dt (s) | skin (d) | seed | simulated (s) | Q ± σ_Q, common window (grains/s) | σ_Q/Q (%) | engine: status, Q ± σ_Q | detected warm-up (s) | wall of flow (s) | CPU of process (s) | max overlap (d) |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
  for r in "${runs[@]}"; do
    read -r name dt skin d <<< "$r"
    read -r q sq nb < <(window_q "$d/run/series.csv")
    cpu=$(awk '/cpu_user_s|cpu_sys_s/ {s += $2} END {printf "%.0f", s}' "$d/cost.txt" 2> /dev/null || echo "?")
    seed=$(sed -n 's/^seed = \([0-9]*\).*/\1/p' "$d/scene.toml")
    jq -r --arg run "$(basename "$d")" --arg dt "$dt" --arg skin "$skin" --arg seed "$seed" --arg cpu "$cpu" \
       --arg q "$q" --arg sq "$sq" '
      def f(n; p): if n == null then "—" else (n * pow(10; p) | round / pow(10; p) | tostring) end;
      ($q | tonumber? // null) as $qq | ($sq | tonumber? // null) as $ss |
      "| \($run) | \($dt) | \($skin) | \($seed) | \(f(.simulated_s; 2)) | " +
      (if $qq == null then "—" else "\(f($qq; 1)) ± \(f($ss; 1))" end) + " | " +
      (if $qq == null then "—" else f(100 * $ss / $qq; 2) end) + " | \(.status)" +
      (if .status == "steady" then ", \(f(.Q_grains_per_s; 1)) ± \(f(.Q_se_grains_per_s; 1))" else " (drift z = \(f(.drift_z; 1)))" end) +
      " | \(f(.warmup_s; 3)) | \(f(.wall_s; 0)) | \($cpu) | \(f(.max_overlap_d; 4)) |"' "$d/run/results.json"
  done
  echo
  echo "Pooled over realisations (mean; σ = sqrt(Σσ²)/k), against the pooled reference dt = 1e-6 s, skin 0.2 d:"
  echo
  echo "| case | dt (s) | skin (d) | runs | Q ± σ_Q (grains/s) | ΔQ/Q_ref ± σ (%) | ΔQ/σ |"
  echo "|---|---|---|---|---|---|---|"
  for c in "${cases[@]}"; do
    read -r name dt skin <<< "$c"
    [[ -n "${pool_q[$name]:-}" ]] && delta "$name" "$dt" "$skin" "${pool_q[$name]}" "${pool_s[$name]}" "${pool_k[$name]}"
  done
  echo
  echo "Pooled by dt over every skin:"
  echo
  echo "| group | dt (s) | skin (d) | runs | Q ± σ_Q (grains/s) | ΔQ/Q_ref ± σ (%) | ΔQ/σ |"
  echo "|---|---|---|---|---|---|---|"
  for dt in $(tr ' ' '\n' <<< "${!by_dt[@]}" | sort -g); do
    read -r pq ps pk < <(pool "${by_dt[$dt]}")
    delta "dt = $dt" "$dt" "all" "$pq" "$ps" "$pk"
  done
} > "$table.tmp"
mv "$table.tmp" "$table"
cat "$table"
