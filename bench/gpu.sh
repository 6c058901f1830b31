#!/usr/bin/env bash
# Simulation benchmark on an NVIDIA GPU at sizes that fill the card.
#
#   bash bench/gpu.sh            # on the GPU machine, from the repository root
#   GPU_QUICK=1 bash bench/gpu.sh  # tiny sizes; also runs on a CPU-only machine (no install)
#
# Sizes (env vars): GPU_BATCH (default 100000 experiments), GPU_N (65536 samples),
# GPU_DTYPES (float32,float64), GPU_METHODS (lifted,fft; "scan" runs N sequential steps per chunk and is slow at N = 65536), GPU_PEER_BATCH (lfilter loop on
# the host over this many experiments, per-experiment time; default 20).
# Memory guard: one float64 array of 1e5 x 65536 is 52 GB, so the batch is run as consecutive
# chunks of GPU_CHUNK experiments (default: what fits in about a quarter of the free GPU memory
# for input + output + the lifted temporaries); the reported time is the total over all chunks.
# Then, unless GPU_CPU_RUN=0, the same user path on the host's CPU cores (JAX_PLATFORMS=cpu) at
# the sizes of issue 19 (1000 x 16384, SISO order 8 and 2x2 order 16, lifted, float64 and
# float32, against lfilter in the same run): the 2-core development machine cannot say whether
# the lifted method's lead over the single-threaded lfilter grows with the core count.
# Then, unless GPU_MC_RUN=0, the Monte Carlo study of bench/montecarlo_scaling.py (Procedure 2,
# two-mass, N = 1024) run by `jaxhinf montecarlo` on every device of the machine, GPU_MC_N
# realizations (default 4096), at most GPU_MC_TIMEOUT (default 180 s).
# Output: bench/results/simulation_gpu.json, bench/results/simulation_cpu_host.json and
# bench/results/montecarlo_scaling_gpu.json.
# Budget: about 6 minutes for the GPU part (install ~1-2 min, then the runs; reduce GPU_BATCH if
# the card is slow), at most GPU_CPU_TIMEOUT (default 240 s) for the CPU part (2 min 11 s on
# 2 cores).
set -euo pipefail
cd "$(dirname "$0")/.."

if [[ "${GPU_QUICK:-0}" == "1" ]]; then
  : "${GPU_BATCH:=16}" "${GPU_N:=1024}" "${GPU_PEER_BATCH:=4}"
else
  if ! python -c "import jax, sys; sys.exit(jax.default_backend() != 'gpu')" 2>/dev/null; then
    echo "== installing jaxhinf with jax[cuda12] (quiet)" >&2
    pip install -q -e . "jax[cuda12]" >&2
  fi
  : "${GPU_BATCH:=100000}" "${GPU_N:=65536}" "${GPU_PEER_BATCH:=20}"
fi
: "${GPU_DTYPES:=float32,float64}" "${GPU_METHODS:=lifted,fft}" "${GPU_REPEATS:=3}"

if [[ -z "${GPU_CHUNK:-}" ]]; then
  GPU_CHUNK=$(python - "$GPU_BATCH" "$GPU_N" <<'PY'
import sys
batch, N = int(sys.argv[1]), int(sys.argv[2])
try:
    import jax
    stats = jax.devices()[0].memory_stats() or {}
    free = stats.get("bytes_limit", 0) - stats.get("bytes_in_use", 0)
except Exception:
    free = 0
if free <= 0:
    free = 8 << 30
# float64, MIMO 2x2: input + output + ~2 temporaries of the output size -> ~8 arrays of
# 2 * N * 8 bytes per experiment; keep it within a quarter of the free memory.
per_exp = 8 * 2 * N * 8
print(max(1, min(batch, int(free // 4 // per_exp))))
PY
)
fi
echo "== batch $GPU_BATCH, N $GPU_N, chunk $GPU_CHUNK (batch run as $(( (GPU_BATCH + GPU_CHUNK - 1) / GPU_CHUNK )) chunks), dtypes $GPU_DTYPES" >&2

export BENCH_SIM_BATCH="$GPU_BATCH" BENCH_SIM_N="$GPU_N" BENCH_SIM_CHUNK="$GPU_CHUNK" \
  BENCH_SIM_DTYPES="$GPU_DTYPES" BENCH_SIM_METHODS="$GPU_METHODS" \
  BENCH_SIM_PEER_BATCH="$GPU_PEER_BATCH" BENCH_SIM_EXACT=0 BENCH_SIM_REPEATS="$GPU_REPEATS" \
  BENCH_SIM_HUGETLB=0 BENCH_SIM_USER_METHODS="${GPU_USER_METHODS:-lifted}" \
  BENCH_SIM_OUT="${BENCH_SIM_OUT:-bench/results/simulation_gpu.json}"

timeout "${GPU_TIMEOUT:-330}" python -m bench.simulation
outs=("$BENCH_SIM_OUT")

if [[ "${GPU_CPU_RUN:-1}" != "0" ]]; then
  cpu_out=bench/results/simulation_cpu_host.json
  if [[ "${GPU_QUICK:-0}" == "1" ]]; then cpu_batch=8 cpu_n=1024; else cpu_batch=1000 cpu_n=16384; fi
  echo "== the same user path on the host CPU ($(nproc) cores), batch $cpu_batch, N $cpu_n" >&2
  JAX_PLATFORMS=cpu BENCH_SIM_BATCH=$cpu_batch BENCH_SIM_N=$cpu_n BENCH_SIM_CHUNK=$cpu_batch \
    BENCH_SIM_DTYPES=float64,float32 BENCH_SIM_METHODS=lifted BENCH_SIM_PEER_BATCH=$cpu_batch \
    BENCH_SIM_OUT=$cpu_out timeout "${GPU_CPU_TIMEOUT:-240}" python -m bench.simulation
  outs+=("$cpu_out")
fi

if [[ "${GPU_MC_RUN:-1}" != "0" ]]; then
  if [[ "${GPU_QUICK:-0}" == "1" ]]; then mc_n=64; else mc_n=${GPU_MC_N:-4096}; fi
  echo "== the Monte Carlo study on every device, n = $mc_n" >&2
  BENCH_MCS_N=$mc_n timeout "${GPU_MC_TIMEOUT:-180}" python -m bench.montecarlo_scaling
fi

for out in "${outs[@]}"; do
python - "$out" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
m = d["machine"]
print(f"\n{m['device']} ({m['platform']}, {m['cores']} host cores), jax {m['jax']}, "
      f"batch {d['config']['batch']}, N {d['config']['N']}, chunk {d['config']['chunk']}")
print(f"{'case':10s} {'method':52s} {'ms/exp':>10s} {'x lfilter':>10s} {'rel err':>9s}")
for t in d["tables"]:
    for r in t["rows"]:
        if r[0].startswith(("jh.", "kernels.", "floor")):
            sp = f"{r[4]:.1f}" if r[4] else "-"
            err = f"{r[6]:9.1e}" if r[6] is not None else "        -"
            print(f"{t['title'].split(':')[0]:10s} {r[0]:52s} {r[3]:10.4f} {sp:>10s} {err}")
PY
done
