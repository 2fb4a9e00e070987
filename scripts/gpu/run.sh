#!/usr/bin/env bash
# The one remote command of issue #17 (docs/gpu.md): on the GPU machine, from
# the repository root, with .gpu_carry/ carried (scripts/gpu/prepare_carry.sh):
#
#   bash scripts/gpu/run.sh
#
# Steps, each logged to $OUT/run.log, a one-line status per step in
# $OUT/summary.txt (and on stdout as it goes), everything time-boxed to BUDGET_S seconds
# of wall time (default 540: the device tool's 10-minute command, less a
# margin for the copy back):
#   1. configure Release + Ninja against PyTorch's LibTorch
#      (torch.utils.cmake_prefix_path) and the carried Debian prefix; build;
#   2. ctest, the CUDA tests ([cuda]) included;
#   3. bench train and bench body on cuda;
#   4. train configs/paper.yaml in the minutes left (SIGINT at the deadline:
#      the trainer saves a checkpoint and stops), export the model (fp16) and
#      pack val.csv, metrics.csv, the figures and the logs into $OUT.
#
# Environment:
#   DRY_RUN=1       CPU rehearsal here: Debian's LibTorch, BUILD_DIR=build-gpu-dry,
#                   device cpu, tiny step counts, $OUT defaults to out/gpu_dry
#   BUILD_DIR=DIR   build folder (default build-gpu; on a warm machine the
#                   second call reuses it)
#   SKIP_BUILD=1    use BUILD_DIR as it is (no configure/build)
#   SKIP_TESTS=1, SKIP_BENCH=1, SKIP_TRAIN=1
#   RUN_DIR=DIR     training folder (default runs/gpu_paper); if it holds a
#                   checkpoint (warm machine, second call) training resumes it
#                   exactly (--resume)
#   INIT_WEIGHTS=F  start from these weights instead (a cold machine: the model
#                   file an earlier call returned, reassembled into .gpu_resume/
#                   and carried; docs/gpu.md); the optimiser starts fresh
#   AUTOCAST=bf16   encoder under bf16 autocast (runtime.autocast); AUTOCAST=off
#   TRAIN_SET="k=v ..." extra --set overrides for the training run
#   BUDGET_S=540    total wall seconds; TEST_BUDGET_S=150 for ctest
set -uo pipefail
cd "$(dirname "$0")/../.."
ROOT_DIR=$(pwd)
T0=$(date +%s)
DRY_RUN=${DRY_RUN:-0}
BUDGET_S=${BUDGET_S:-540}
AUTOCAST=${AUTOCAST:-bf16}
if [ "$DRY_RUN" = 1 ]; then
  OUT=${OUT:-$ROOT_DIR/out/gpu_dry}
  BUILD_DIR=${BUILD_DIR:-build-gpu-dry}
  DEVICE=cpu
  RUN_DIR=${RUN_DIR:-runs/gpu_dry}
else
  : "${OUT:?OUT must be set (the device tool sets it)}"
  BUILD_DIR=${BUILD_DIR:-build-gpu}
  DEVICE=${DEVICE:-cuda}
  RUN_DIR=${RUN_DIR:-runs/gpu_paper}
fi
mkdir -p "$OUT"
LOG=$OUT/run.log
SUMMARY=$OUT/summary.txt
: >"$LOG"
: >"$SUMMARY"
JOBS=${JOBS:-$(nproc)}
elapsed() { echo $(( $(date +%s) - T0 )); }
left() { echo $(( BUDGET_S - $(elapsed) )); }
note() { echo "[gpu $(elapsed)s] $*" | tee -a "$SUMMARY"; }
step() { echo "== [$(elapsed)s] $*" >>"$LOG"; }

note "start: dry_run=$DRY_RUN device=$DEVICE build=$BUILD_DIR run=$RUN_DIR autocast=$AUTOCAST budget=${BUDGET_S}s jobs=$JOBS"
{ uname -a; nproc; free -g | head -2; nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv 2>&1 | head -3; } >>"$LOG" 2>&1

# 1. Configure and build --------------------------------------------------------
if [ "$DRY_RUN" = 1 ]; then
  PREFIX=""   # Debian's LibTorch and libraries, as scripts/setup.sh uses them
else
  [ -f .gpu_carry/env.sh ] || { note "FAIL: .gpu_carry/env.sh missing (run scripts/gpu/prepare_carry.sh here and carry .gpu_carry)"; exit 1; }
  # shellcheck disable=SC1091
  source .gpu_carry/env.sh
  TORCH_PREFIX=$(python3 -c 'import torch; print(torch.utils.cmake_prefix_path)')
  TORCH_INFO=$(python3 -c 'import torch; print(torch.__version__, "cuda", torch.version.cuda, "cxx11abi", torch._C._GLIBCXX_USE_CXX11_ABI, "gpu", torch.cuda.get_device_name(0) if torch.cuda.is_available() else "none")' 2>&1)
  note "torch: $TORCH_INFO"
  case "$TORCH_INFO" in *"cxx11abi False"*) note "FAIL: this LibTorch uses the pre-C++11 string ABI; the carried Debian libraries use the new one"; exit 1 ;; esac
  PREFIX="$TORCH_PREFIX;$MSHAPE_CARRY_PREFIX"
  # PyTorch's CUDA CMake config wants an architecture; Hopper for H100/H200.
  export TORCH_CUDA_ARCH_LIST=${TORCH_CUDA_ARCH_LIST:-9.0}
fi
if [ "${SKIP_BUILD:-0}" != 1 ]; then
  step "configure"
  if ! cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release \
      ${PREFIX:+-DCMAKE_PREFIX_PATH="$PREFIX"} ${CMAKE_ARGS:-} >>"$LOG" 2>&1; then
    note "FAIL: configure (see run.log)"; tail -n 40 "$LOG"; exit 1
  fi
  grep -E "mshape: c10d|Found Torch|CUDA" "$LOG" | tail -n 4 | sed 's/^/  /' | tee -a "$SUMMARY"
  step "build"
  if ! cmake --build "$BUILD_DIR" -j "$JOBS" >>"$LOG" 2>&1; then
    note "FAIL: build (see run.log)"; grep -E "error|Error" "$LOG" | head -n 30; exit 1
  fi
  note "build ok ($(grep -c "warning:" "$LOG") warnings)"
else
  note "build skipped (SKIP_BUILD=1, using $BUILD_DIR)"
fi
BIN=$BUILD_DIR/bin
[ -x "$BIN/train" ] || { note "FAIL: $BIN/train missing"; exit 1; }
# The default body model is generated, not committed.
if [ ! -f data/body_models/open_body_neutral.npz ]; then
  "$BIN/build_body_model" --out data/body_models/open_body_neutral.npz >>"$LOG" 2>&1 \
    || { note "FAIL: build_body_model"; exit 1; }
fi

# 2. Tests -------------------------------------------------------------------
if [ "${SKIP_TESTS:-0}" != 1 ]; then
  step "ctest"
  TEST_BUDGET_S=${TEST_BUDGET_S:-150}
  if [ "$DRY_RUN" = 1 ]; then TEST_ARGS=(-R "${TEST_REGEX:-cuda|CUDA}"); else TEST_ARGS=(); fi
  timeout "$TEST_BUDGET_S" ctest --test-dir "$BUILD_DIR" -j "$JOBS" --output-on-failure \
      --timeout 120 "${TEST_ARGS[@]}" >"$OUT/ctest.log" 2>&1
  rc=$?
  note "ctest rc=$rc: $(grep -E "tests passed|tests failed" "$OUT/ctest.log" | tail -n1)"
  grep -E "SKIPPED|\(Failed\)|\*\*\*Failed|Timeout" "$OUT/ctest.log" | head -n 20 | sed 's/^/  /' | tee -a "$SUMMARY"
  # The CUDA tests themselves, with their WARN lines (skipped or passed).
  for t in "$BIN"/tests_*; do
    "$t" "[cuda]" --success 2>&1 | grep -E "SKIPPED|passed|failed" | tail -n 2 | sed "s|^|  $(basename "$t") [cuda]: |" >>"$SUMMARY"
  done
fi

# 3. Benchmarks ------------------------------------------------------------------
if [ "${SKIP_BENCH:-0}" != 1 ]; then
  step "bench"
  if [ "$DRY_RUN" = 1 ]; then
    BT=(--resolutions 64 --threads 2 --batch 8 --steps 2 --warmup 1)
    BB=(--batches 32 --threads 2 --min-time 0.1 --repeats 2)
  else
    BT=(--resolutions 128,256 --threads "$JOBS" --batch 120 --steps 10 --warmup 3)
    BB=(--batches 32,256,1024 --threads "$JOBS" --min-time 0.5)
  fi
  {
    echo "# bench train, random proxies"
    timeout 120 "$BIN/bench" train --device "$DEVICE" "${BT[@]}"
    echo "# bench train, synthetic data on $((JOBS > 2 ? JOBS - 2 : 1)) threads (data-wait share)"
    timeout 120 "$BIN/bench" train --device "$DEVICE" "${BT[@]}" --data-workers $((JOBS > 2 ? JOBS - 2 : 1))
    echo "# bench body"
    timeout 120 "$BIN/bench" body --device "$DEVICE" "${BB[@]}"
  } >"$OUT/bench.txt" 2>&1
  note "bench rc=$? (bench.txt):"
  grep -vE "^\[|^# loadavg" "$OUT/bench.txt" | head -n 24 | sed 's/^/  /' | tee -a "$SUMMARY"
fi

# 4. Training --------------------------------------------------------------------
if [ "${SKIP_TRAIN:-0}" != 1 ]; then
  RESERVE=45  # export, packing, copy back
  TRAIN_S=$(( $(left) - RESERVE ))
  if [ "$TRAIN_S" -lt 20 ]; then
    note "train skipped: only $(left)s left"
  else
    step "train (${TRAIN_S}s)"
    SETS=(--set "runtime.device=$DEVICE")
    [ "$AUTOCAST" != off ] && SETS+=(--set "runtime.autocast=$AUTOCAST")
    if [ "$DRY_RUN" = 1 ]; then
      SETS+=(--set synth.resolution=64 --set batch_size=4 --set steps=6 --set val_every=3
             --set val_samples=8 --set checkpoint_every=3 --set log_every=1 --set plot_every=3
             --set data_workers=2 --set network.encoder.width=16 --set runtime.threads=2)
    else
      SETS+=(--set "data_workers=$((JOBS > 2 ? JOBS - 2 : 1))" --set prefetch=16
             --set checkpoint_every=500 --set val_every=1000 --set log_every=20)
    fi
    for kv in ${TRAIN_SET:-}; do SETS+=(--set "$kv"); done
    if [ -f "$RUN_DIR/checkpoints/latest" ]; then
      MODE=(--resume)
      note "train: resuming $RUN_DIR at $(cat "$RUN_DIR/checkpoints/latest")"
    else
      MODE=()
      [ -n "${INIT_WEIGHTS:-}" ] && SETS+=(--set "init_weights=$INIT_WEIGHTS")
      note "train: fresh run in $RUN_DIR${INIT_WEIGHTS:+ from $INIT_WEIGHTS}"
    fi
    timeout -s INT -k 30 "$TRAIN_S" "$BIN/train" --config configs/paper.yaml --out "$RUN_DIR" \
        "${MODE[@]}" "${SETS[@]}" >>"$LOG" 2>&1
    rc=$?
    note "train rc=$rc (124/130 = stopped at the deadline, checkpoint saved)"
    if [ -f "$RUN_DIR/val.csv" ]; then
      note "val.csv (last rows):"; tail -n 3 "$RUN_DIR/val.csv" | sed 's/^/  /' | tee -a "$SUMMARY"
      tail -n 2 "$RUN_DIR/metrics.csv" | sed 's/^/  metrics: /' | tee -a "$SUMMARY"
    fi
    if [ -f "$RUN_DIR/checkpoints/latest" ]; then
      # fp16 model file (half the size; pipeline/model_file.h), in ≤ 15 MiB parts
      # (the device tool returns files of at most 16 MiB).
      "$BIN/export_model" --checkpoint "$RUN_DIR" --out "$OUT/model_fp16.pt" --fp16 >>"$LOG" 2>&1 \
        || note "export_model failed (see run.log)"
      if [ -f "$OUT/model_fp16.pt" ]; then
        (cd "$OUT" && split -b 15M -d model_fp16.pt model_fp16.pt.part && rm model_fp16.pt)
        note "model: $(ls "$OUT" | grep -c part) part(s) model_fp16.pt.partNN (cat them back together)"
      fi
    fi
  fi
fi

# Pack the run folder's small files (val.csv, metrics.csv, figures, config,
# log) with the logs: $OUT comes back as at most 8 files.
tar -czf "$OUT/run_files.tgz" -C "$(dirname "$RUN_DIR")" \
    $(cd "$(dirname "$RUN_DIR")" && ls -d "$(basename "$RUN_DIR")"/{config.yaml,log.txt,metrics.csv,val.csv,loss.png,val.png} 2>/dev/null) \
    2>/dev/null || true
note "done in $(elapsed)s; \$OUT: $(ls "$OUT" | tr '\n' ' ')"
