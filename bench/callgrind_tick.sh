#!/bin/bash
# Machine instructions per lockstep SIL tick, counted by valgrind callgrind (deterministic,
# whatever the machine's load): a run until 1 s after docking minus the same start-up with no
# run, divided by the ticks. OpenBLAS's idle thread is kept out (OPENBLAS_NUM_THREADS=1) and
# address randomisation off (setarch -R), so repeated runs of one tree agree.
#
#   bench/callgrind_tick.sh [diffdrive|ackermann]      (from the repository root)
set -euo pipefail
VEHICLE=${1:-diffdrive}
case "$VEHICLE" in diffdrive|ackermann) ;; *)
  echo "vehicle = '$VEHICLE': expected diffdrive or ackermann" >&2; exit 2;; esac
command -v valgrind >/dev/null || { echo "valgrind not found: apt-get install valgrind" >&2; exit 2; }
ROOT=$(cd "$(dirname "$0")/.." && pwd)
PY=${PYTHON:-$ROOT/.venv/bin/python}
count() {  # $1 = simulated seconds to run (0: start-up only) -> "TICKS n Collected m"
  cd "$ROOT" && OPENBLAS_NUM_THREADS=1 PYTHONHASHSEED=0 PYTHONPATH="$ROOT" setarch "$(uname -m)" -R \
    valgrind --tool=callgrind --callgrind-out-file=/dev/null "$PY" -c "
from bench.rig import SilRig
from controller.clock import SimClock
from controller.runner import FixedRateRunner
c = SimClock(); r = SilRig(c, vehicle='$VEHICLE')
s = FixedRateRunner(c, r.rate_hz, r.tick).run(duration_s=$1, stop_when=r.done)
print('TICKS', s.ticks)" 2>&1 | grep -E "Collected|^TICKS" | tr '\n' ' '
}
"$PY" - "$(count 0)" "$(count 90)" "$VEHICLE" <<'PY'
import re, sys
def parse(s):
    return int(re.search(r"TICKS (\d+)", s).group(1)), int(re.search(r"Collected : (\d+)", s).group(1))
(t0, c0), (t1, c1) = parse(sys.argv[1]), parse(sys.argv[2])
print(f"{sys.argv[3]}: {(c1 - c0) / (t1 - t0):,.0f} instructions per tick ({t1} ticks)")
PY
