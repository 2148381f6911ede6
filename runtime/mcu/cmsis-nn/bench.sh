#!/usr/bin/env bash
# The detector's convolutions and the default network's forward pass side
# by side with CMSIS-NN's int8 kernels on the Cortex-M4F (a benchmark, not
# part of CI): builds CMSIS-NN and bench.c with Debian's gcc-arm-none-eabi
# (-O2, the Cortex-M4F's DSP extension and FPU), runs the image in QEMU's
# MPS2-AN386 with -icount shift=0 as runtime/mcu/check.sh does, and counts
# instructions the same way (SysTick, calibrated by a loop of two
# instructions). It runs check.sh in the same go for tfdqn's counts of the
# same work (`detector_conv_instructions`, `infer_instructions`), and fails
# unless CMSIS-NN's heat map equals the host's byte for byte and its
# decisions the host's moves.
#
#   bash runtime/mcu/cmsis-nn/bench.sh CMSIS_NN_DIR [--json FILE]
#
# CMSIS_NN_DIR: a checkout of https://github.com/ARM-software/CMSIS-NN.
# Needs gcc-arm-none-eabi and libnewlib-arm-none-eabi (apt), and what
# check.sh needs (qemu-system-arm, rustup's thumbv7em-none-eabihf).
set -euo pipefail
cmsis="${1:?usage: bench.sh CMSIS_NN_DIR [--json FILE]}"
json_out=""
if [ "${2:-}" = "--json" ]; then
    json_out="${3:?--json needs a file}"
fi
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../../.." && pwd)"
[ -f "$cmsis/Include/arm_nnfunctions.h" ] || {
    echo "cmsis-nn-bench: FAILED: $cmsis is not a CMSIS-NN checkout (no Include/arm_nnfunctions.h)" >&2
    exit 1
}
command -v arm-none-eabi-gcc >/dev/null || {
    echo "cmsis-nn-bench: FAILED: arm-none-eabi-gcc is not installed (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)" >&2
    exit 1
}
build="$(mktemp -d)"
trap 'rm -rf "$build"' EXIT

echo "cmsis-nn-bench: the detector's layers and the golden policy as C"
(cd "$repo" && cargo run --quiet --release -p tfdqn-tools --example detector_c_header -- "$build/detector_layers.h")
(cd "$repo" && cargo run --quiet --release -p tfdqn-tools --example policy_c_header -- "$build/policy_layers.h")

echo "cmsis-nn-bench: building CMSIS-NN with $(arm-none-eabi-gcc --version | sed -n 1p)"
flags=(-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -O2
    -ffunction-sections -fdata-sections -I"$cmsis/Include" -I"$build")
objs=()
# The int8 convolutions and dense layers and what they call; the float
# sources are left out.
for src in "$cmsis"/Source/ConvolutionFunctions/*_s8*.c "$cmsis"/Source/FullyConnectedFunctions/*_s8*.c \
    "$cmsis"/Source/NNSupportFunctions/*.c; do
    case "$src" in *_f16.c | *_f32.c) continue ;; esac
    obj="$build/$(basename "$src" .c).o"
    arm-none-eabi-gcc "${flags[@]}" -c "$src" -o "$obj"
    objs+=("$obj")
done
arm-none-eabi-gcc "${flags[@]}" -c "$here/bench.c" -o "$build/bench.o"
arm-none-eabi-gcc "${flags[@]}" -c "$here/startup.c" -o "$build/startup.o"
arm-none-eabi-gcc "${flags[@]}" -nostartfiles -T "$here/link.ld" -Wl,--gc-sections \
    "$build/startup.o" "$build/bench.o" "${objs[@]}" -lm -lc -lgcc -o "$build/bench.elf"

echo "cmsis-nn-bench: running in qemu-system-arm -machine mps2-an386"
# SYS_WRITE0 prints on QEMU's standard error: both are the image's output.
out="$(timeout 120 qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic -icount shift=0 \
    -semihosting-config enable=on,target=native -kernel "$build/bench.elf" 2>&1)" || {
    echo "cmsis-nn-bench: FAILED: the image exited non-zero (a kernel's error, a heat map unlike the host's, or a move):" >&2
    echo "$out" >&2
    exit 1
}
field() { sed -n "s/^$1=//p" <<<"$out"; }
count() { # ticks, passes -> instructions a pass
    awk -v c="$(field systick_2m_instructions)" -v n="$2" -v d="$1" \
        'BEGIN { printf "%.0f", d * (2000000 / c) / n }'
}
plain="$(count "$(field systick_convolve_s8)" "$(field repeats)")"
wrapper="$(count "$(field systick_wrapper_s8)" "$(field repeats)")"
dense="$(count "$(field systick_dense)" "$(field dense_repeats)")"
macs="$(field macs)"

echo "cmsis-nn-bench: tfdqn's count of the same layers (runtime/mcu/check.sh)"
bash "$repo/runtime/mcu/check.sh" --json "$build/mcu.json" >"$build/mcu.log"
ours="$(sed -n 's/.*"detector_conv_instructions": \([0-9]*\).*/\1/p' "$build/mcu.json")"
ours_dense="$(sed -n 's/.*"infer_instructions": \([0-9]*\).*/\1/p' "$build/mcu.json")"
ours_macs="$(sed -n 's/.*"detector_macs": \([0-9]*\).*/\1/p' "$build/mcu.json")"
[ "$ours_macs" = "$macs" ] || {
    echo "cmsis-nn-bench: FAILED: check.sh timed $ours_macs MACs and this image $macs" >&2
    exit 1
}
awk -v o="$ours" -v p="$plain" -v w="$wrapper" -v m="$macs" 'BEGIN {
    printf "cmsis-nn-bench: the detector, %d MACs; tfdqn %.0f instructions (%.2f a MAC); arm_convolve_s8 %.0f (%.2f); arm_convolve_wrapper_s8 %.0f (%.2f); tfdqn / arm_convolve_s8 = %.3f\n", m, o, o / m, p, p / m, w, w / m, o / p
}'
awk -v o="$ours_dense" -v c="$dense" -v m="$(field dense_macs)" 'BEGIN {
    printf "cmsis-nn-bench: the forward pass, %d MACs; tfdqn %.0f instructions; CMSIS-NN (roundf input, arm_fully_connected_per_channel_s8, argmax) %.0f; tfdqn / CMSIS-NN = %.3f\n", m, o, c, o / c
}'
if [ -n "$json_out" ]; then
    cat >"$json_out" <<JSON
{
  "board": "qemu-system-arm -machine mps2-an386 -icount shift=0",
  "compiler": "$(arm-none-eabi-gcc --version | sed -n 1p)",
  "flags": "${flags[*]:0:5}",
  "heat_map_equal_to_host": true,
  "cmsis_nn_commit": "$(git -C "$cmsis" rev-parse HEAD 2>/dev/null || echo unknown)",
  "macs": $macs,
  "tfdqn_conv_instructions": $ours,
  "cmsis_convolve_s8_instructions": $plain,
  "cmsis_wrapper_s8_instructions": $wrapper,
  "cmsis_im2col_buffer_bytes": $(field buffer_bytes),
  "tfdqn_over_convolve_s8": $(awk -v o="$ours" -v p="$plain" 'BEGIN { printf "%.4f", o / p }'),
  "tfdqn_over_wrapper_s8": $(awk -v o="$ours" -v w="$wrapper" 'BEGIN { printf "%.4f", o / w }'),
  "dense_macs": $(field dense_macs),
  "dense_moves_matched": $(field dense_moves_matched),
  "tfdqn_infer_instructions": $ours_dense,
  "cmsis_dense_instructions": $dense,
  "tfdqn_over_cmsis_dense": $(awk -v o="$ours_dense" -v c="$dense" 'BEGIN { printf "%.4f", o / c }')
}
JSON
    echo "cmsis-nn-bench: figures written to $json_out"
fi
