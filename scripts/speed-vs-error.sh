#!/usr/bin/env bash
# Speed-versus-error study of the time step and the neighbour-list skin (docs/speed-vs-error.md).
#
# Runs data_samples/scenes/dt_study.toml (paper material and stiffness, ~1 000 grains, Q ~ 900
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
#   scripts/speed-vs-error.sh --out out/speed-vs-error --table-only    # rebuild the table from finished runs
# Outputs under --out: <case>/scene.toml (the scene as run), <case>/run/ (results.json, results.h5,
# series.csv), <case>/cost.txt (user/sys CPU and wall seconds of the whole process, exit status),
# <case>/log.txt (stderr), and table.md (the table, with provenance). Existing outputs are not
# overwritten without --force. Needs bash and jq (scripts/debian-packages.txt).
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

usage() { sed -n '2,22p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; }
while (($#)); do
  case "$1" in
    --hopper) hopper=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --duration-s) duration_s=$2; shift 2 ;;
    --jobs) jobs=$2; shift 2 ;;
    --scene) scene=$2; shift 2 ;;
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
  local name=$1 dt=$2 skin=$3
  local dir="$out/$name"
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
  { sed -e "s/^step_s = .*/step_s = $dt  # speed-vs-error case $name/" "$scene"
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

if ((table_only == 0)); then
  mkdir -p "$out"
  for c in "${cases[@]}"; do
    # shellcheck disable=SC2086
    run_case $c &
    while (($(jobs -rp | wc -l) >= jobs)); do wait -n || true; done
  done
  wait
fi

# ---- the table ----
table="$out/table.md"
if [[ -e "$table" && $force -eq 0 && $table_only -eq 0 ]]; then
  echo "speed-vs-error.sh: $table exists (use --force)" >&2
  exit 2
fi
ref="$out/dt1e-6/run/results.json"
[[ -f "$ref" ]] || { echo "speed-vs-error.sh: the reference run $ref is missing" >&2; exit 2; }
q_ref=$(jq -r '.Q_grains_per_s // empty' "$ref")
s_ref=$(jq -r '.Q_se_grains_per_s // empty' "$ref")
[[ -n "$q_ref" ]] || { echo "speed-vs-error.sh: the reference run is not steady ($(jq -r .status "$ref"))" >&2; exit 2; }
{
  echo "<!-- generated by scripts/speed-vs-error.sh on $(date -u +%Y-%m-%dT%H:%M:%SZ) -->"
  echo "<!-- hopper: $("$hopper" --version | head -1); scene: $(basename "$scene"), --duration-s $duration_s, 1 thread, nice -n 19 -->"
  echo "<!-- provenance of each run: <case>/run/results.json (\"provenance\") -->"
  echo
  echo "| case | dt (s) | skin (d) | status | Q ± σ_Q (grains/s) | σ_Q/Q (%) | ΔQ/Q_ref ± σ (%) | ΔQ/σ | warm-up (s) | steady (s) | wall of flow (s) | CPU of process (s) | max overlap (d) |"
  echo "|---|---|---|---|---|---|---|---|---|---|---|---|---|"
  for c in "${cases[@]}"; do
    read -r name dt skin <<< "$c"
    j="$out/$name/run/results.json"
    cost="$out/$name/cost.txt"
    if [[ ! -f "$j" ]]; then echo "| $name | $dt | $skin | not run | | | | | | | | | |"; continue; fi
    cpu=$(awk '/cpu_user_s|cpu_sys_s/ {s += $2} END {printf "%.0f", s}' "$cost" 2> /dev/null || echo "?")
    jq -r --arg name "$name" --arg dt "$dt" --arg skin "$skin" --arg cpu "$cpu" \
       --argjson qr "$q_ref" --argjson sr "$s_ref" --argjson dur "$duration_s" '
      def f(n; p): if n == null then "—" else (n * pow(10; p) | round / pow(10; p) | tostring) end;
      if .status == "steady" then
        (.Q_grains_per_s) as $q | (.Q_se_grains_per_s) as $s |
        (100 * ($q - $qr) / $qr) as $d |
        (100 * (($s / $qr) * ($s / $qr) + ($q * $sr / ($qr * $qr)) * ($q * $sr / ($qr * $qr))) | sqrt) as $ds |
        "| \($name) | \($dt) | \($skin) | steady | \(f($q; 1)) ± \(f($s; 1)) | \(f(100 * $s / $q; 2)) | " +
        (if $name == "dt1e-6" then "reference" else "\(f($d; 2)) ± \(f($ds; 2))" end) + " | " +
        (if $name == "dt1e-6" then "—" else f($d / $ds; 1) end) +
        " | \(f(.warmup_s; 3)) | \(f(.simulated_s - .warmup_s; 2)) | \(f(.wall_s; 0)) | \($cpu) | \(f(.max_overlap_d; 4)) |"
      else
        "| \($name) | \($dt) | \($skin) | \(.status) | — | — | — | — | — | — | \(f(.wall_s; 0)) | \($cpu) | \(f(.max_overlap_d; 4)) |"
      end' "$j"
  done
} > "$table.tmp"
mv "$table.tmp" "$table"
cat "$table"
