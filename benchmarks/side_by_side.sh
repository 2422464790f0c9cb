#!/usr/bin/env bash
# Our tick benchmark and the peers (TSID, placo; ../shared/peers/run.sh) alternately, ROUNDS times,
# on one core with one BLAS thread, so the numbers share the machine's state. The machine has 2
# cores and is shared: CPU picks the core (default 1). Every invocation is appended to
# benchmarks/results/side_by_side.txt.
#
#     benchmarks/side_by_side.sh      # ROUNDS=3 CPU=1 PEERS=../shared/peers (relative to the repository)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
ROUNDS=${ROUNDS:-3}
CPU=${CPU:-1}
PEERS=${PEERS:-$root/../shared/peers}
if [ ! -x "$PEERS/run.sh" ]; then
  echo "side_by_side.sh: no peers' harness at $PEERS/run.sh (set PEERS to the directory holding it)" >&2
  exit 2
fi
log="$here/results/side_by_side.txt"
mkdir -p "$here/results"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1
{
  echo "# $(date -u '+%Y-%m-%d %H:%M UTC')  cpu $CPU  rounds $ROUNDS"
  for i in $(seq "$ROUNDS"); do
    echo "## round $i"
    (cd "$root" && taskset -c "$CPU" .venv/bin/python benchmarks/tick_benchmark.py --repeat 2 \
        --out "$here/results/tick_benchmark_round$i.json" | grep safewbc)
    PEERS_CPU=$CPU "$PEERS/run.sh" | grep -E "TICK total|computeProblemData|SolverHQuadProgFast.solve|update_kinematics|DynamicsSolver.solve"
  done
} | tee -a "$log"
