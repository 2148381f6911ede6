#!/usr/bin/env bash
# The runtime on a Cortex-M4F (called by .ci/run, runnable by hand from
# anywhere): builds `runtime/mcu` for thumbv7em-none-eabihf, runs it in
# QEMU's MPS2-AN386 board, and fails unless
#   1. every golden vector's Q-values and move equal the x86-64 host's, bit
#      for bit (runtime/tests/data/golden_vectors.txt);
#   2. the decide path (nostd-check's: load, target seen, target lost so the
#      sweep flies, a building moving in) picks the move the host's no_std
#      program picks;
#   3. the road-map belief (nostd-check's script on the golden map) ends
#      with the particles and weights of the host's no_std program, bit for
#      bit;
# it prints flash and static RAM of the decide-only image, the firmware
# image and the check image, and the peak stack of Blob::load and of one
# Agent::step (measured on the target by stack painting). The firmware image
# (the MAVLink link on the board's UART) is flown against the simulated
# vehicle by `tfdqn sitl run --firmware qemu` and by
# firmware-sim/tests/pil.rs (processor in the loop), not here: it needs a
# vehicle.
#
# Needs rustup's thumbv7em-none-eabihf target (`rustup target add
# thumbv7em-none-eabihf`, which .ci/run does) and qemu-system-arm. Debian's
# own Rust (1.85, with the library source for -Zbuild-std) cannot build
# heapless 0.9, which needs a newer core.
#
#   bash runtime/mcu/check.sh [--json FILE]   (FILE: the figures as JSON,
#   as docs/results/mcu/*.json hold them for the docs)
set -euo pipefail
json_out=""
if [ "${1:-}" = "--json" ]; then
    json_out="${2:?--json needs a file}"
fi
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
target_dir="${CARGO_TARGET_DIR:-$repo/target}/mcu"
triple=thumbv7em-none-eabihf

if ! rustup target list --installed 2>/dev/null | grep -qx "$triple"; then
    echo "mcu-check: FAILED: rustup's $triple target is not installed (rustup target add $triple)" >&2
    exit 1
fi
command -v qemu-system-arm >/dev/null || {
    echo "mcu-check: FAILED: qemu-system-arm is not installed (apt-get install qemu-system-arm)" >&2
    exit 1
}

echo "mcu-check: building for $triple"
(cd "$here" && cargo build --quiet --release --target-dir "$target_dir")
# The workspace's clippy (.ci/run) does not see this crate, which only
# builds for the board: lint its images here, with the same deny.
(cd "$here" && cargo clippy --quiet --release --target-dir "$target_dir" --bins -- -D warnings)
bin="$target_dir/$triple/release"

run_qemu() { # image -> its semihosting output; fails on a non-zero exit or a hang
    # -icount shift=0: every guest instruction is 1 ns of virtual time, which
    # the board's SysTick counts (the check image's instruction counts).
    timeout 60 qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic -icount shift=0 \
        -semihosting-config enable=on,target=native -kernel "$1"
}

echo "mcu-check: running in qemu-system-arm -machine mps2-an386"
if ! out="$(run_qemu "$bin/tfdqn-mcu")"; then
    echo "mcu-check: FAILED: the check image exited non-zero:" >&2
    echo "$out" >&2
    exit 1
fi
field() { sed -n "s/^$1=//p" <<<"$out"; }
golden="$(field golden)"
echo "mcu-check: golden vectors bit-exact on Cortex-M4F: $golden"
if [ -z "$golden" ] || [ "${golden%/*}" != "${golden#*/}" ]; then
    echo "mcu-check: FAILED: golden vectors differ from the host's" >&2
    exit 1
fi
detector="$(field detector)"
echo "mcu-check: the shipped detector's golden frames bit-exact on Cortex-M4F (heat maps and detections): $detector"
if [ -z "$detector" ] || [ "${detector%/*}" != "${detector#*/}" ]; then
    echo "mcu-check: FAILED: the detector's golden frames differ from the host's" >&2
    exit 1
fi

# The host's no_std program runs the same decide path and exits with its move.
bash "$repo/runtime/nostd-check/check.sh" >/dev/null
set +e
"${CARGO_TARGET_DIR:-$repo/target}/nostd-check/release/tfdqn-nostd-check"
host_move=$?
set -e
mcu_move="$(field decide)"
if [ "$mcu_move" != "$host_move" ]; then
    echo "mcu-check: FAILED: the decide path chose $mcu_move on Cortex-M4F and $host_move on the host" >&2
    exit 1
fi
echo "mcu-check: decide path chose move $mcu_move, as on the host"
host_belief="$("${CARGO_TARGET_DIR:-$repo/target}/nostd-check/release/tfdqn-nostd-check" belief | sed -n 's/^belief=//p')"
mcu_belief="$(field belief)"
if [ -z "$host_belief" ] || [ "$mcu_belief" != "$host_belief" ]; then
    echo "mcu-check: FAILED: the belief's digest is $mcu_belief on Cortex-M4F and $host_belief on the host" >&2
    exit 1
fi
echo "mcu-check: road-map belief bit-exact on Cortex-M4F: digest $mcu_belief, as on the host"

if ! run_qemu "$bin/tfdqn-mcu-decide" >/dev/null; then
    echo "mcu-check: FAILED: tfdqn-mcu-decide exited non-zero on the target" >&2
    exit 1
fi
# Without a policy partition in flash the firmware must refuse to start, saying why.
if fw_out="$(run_qemu "$bin/tfdqn-mcu-firmware" 2>&1)" || ! grep -q "^pil: error: no policy partition" <<<"$fw_out"; then
    echo "mcu-check: FAILED: the firmware image did not refuse an empty policy partition:" >&2
    echo "$fw_out" >&2
    exit 1
fi
echo "mcu-check: the firmware image refuses an empty policy partition: ${fw_out#pil: error: }"

sizes() { # elf -> "flash ram": flash = vector table + text + rodata + data, RAM = data + bss
    local flash=0 ram=0 name size
    while read -r name size; do
        case "$name" in
            .vector_table | .text | .rodata) flash=$((flash + 16#$size)) ;;
            .data) flash=$((flash + 16#$size)); ram=$((ram + 16#$size)) ;;
            .bss | .uninit) ram=$((ram + 16#$size)) ;;
        esac
    done < <(readelf -S -W "$1" | sed -n 's/^ *\[ *[0-9]*\] *\([^ ]*\) *[A-Z_]* *[0-9a-f]* *[0-9a-f]* *\([0-9a-f]*\).*/\1 \2/p')
    echo "$flash $ram"
}
read -r check_flash check_ram <<<"$(sizes "$bin/tfdqn-mcu")"
read -r decide_flash decide_ram <<<"$(sizes "$bin/tfdqn-mcu-decide")"
read -r firmware_flash firmware_ram <<<"$(sizes "$bin/tfdqn-mcu-firmware")"
blob_bytes="$(stat -c %s "$repo/runtime/tests/data/golden.tfdqn")"
echo "mcu-check: decide-only image: flash $decide_flash bytes (the $blob_bytes-byte blob included), static RAM $decide_ram bytes"
echo "mcu-check: firmware image (the MAVLink link on the UART, the common dialect's parser; the blob in its own partition): flash $firmware_flash bytes, static RAM $firmware_ram bytes"
echo "mcu-check: check image (golden vectors and printing included): flash $check_flash bytes, static RAM $check_ram bytes"
echo "mcu-check: peak stack on Cortex-M4F: Blob::load $(field stack_load) bytes, Agent::step $(field stack_step) bytes"
decision_ram=$(($(field agent_bytes) + $(field perception_bytes) + $(field stack_step)))
echo "mcu-check: RAM for one decision: Agent $(field agent_bytes) + Perception $(field perception_bytes) + stack $(field stack_step) = $decision_ram bytes (budget 4096)"
if [ "$decision_ram" -gt 4096 ]; then
    echo "mcu-check: FAILED: one decision needs more than 4 KiB of RAM" >&2
    exit 1
fi

# Instructions: SysTick ticks of a loop of exactly 2,000,000 instructions
# give the instructions per tick (40 at the board's 25 MHz), then the
# forward pass and whole ticks over `repeats` decisions.
calibration="$(field systick_2m_instructions)"
repeats="$(field repeats)"
if [ -z "$calibration" ] || [ "$calibration" -le 0 ]; then
    echo "mcu-check: FAILED: no SysTick calibration (QEMU without -icount?)" >&2
    exit 1
fi
macs="$(field macs)"
read -r infer_instructions step_instructions <<<"$(awk -v c="$calibration" -v n="$repeats" \
    -v i="$(field systick_infer)" -v s="$(field systick_step)" \
    'BEGIN { per_tick = 2000000 / c; printf "%.0f %.0f", i * per_tick / n, s * per_tick / n }')"
awk -v infer="$infer_instructions" -v step="$step_instructions" -v m="$macs" 'BEGIN {
    printf "mcu-check: instructions per decision on ARMv7E-M (qemu -icount): forward pass %.0f (%.2f per MAC, %d MACs), whole tick %.0f; a 168 MHz Cortex-M4 at one instruction a cycle (a lower bound: loads take two) would take %.0f us a tick\n", infer, infer / m, m, step, step / 168
}'
particles="$(field belief_particles)"
belief_instructions="$(awk -v c="$calibration" -v n="$repeats" -v b="$(field systick_belief)" \
    'BEGIN { printf "%.0f", b * (2000000 / c) / n }')"
belief_ram=$(($(field belief_bytes) + $(field stack_belief)))
awk -v b="$belief_instructions" -v p="$particles" -v s="$step_instructions" -v r="$belief_ram" -v d="$decision_ram" 'BEGIN {
    printf "mcu-check: road-map belief, %d particles: %.0f instructions an update (%.1f a particle), RAM %d bytes (the Belief and the stack of an update); with the decision, %.0f instructions and %d bytes a tick (budget 250000 and 24576)\n", p, b, b / p, r, b + s, r + d
}'
# The belief issue's budget for a whole tick with the filter.
if [ $((belief_instructions + step_instructions)) -gt 250000 ] || [ $((belief_ram + decision_ram)) -gt 24576 ]; then
    echo "mcu-check: FAILED: a tick with the belief needs more than 250,000 instructions or 24 KiB of RAM" >&2
    exit 1
fi

# The detector: instructions for one frame from the highest golden
# altitude (the largest network input), its RAM (scratch and stack), and
# its blob beside the general policy's in flash.
detector_instructions="$(awk -v c="$calibration" -v n="$(field detect_repeats)" -v d="$(field systick_detect)" \
    'BEGIN { printf "%.0f", d * (2000000 / c) / n }')"
detector_macs="$(field detector_macs)"
# The convolutions alone on the same network input (no resampling, no
# peaks): the figure cmsis-nn/bench.sh sets beside CMSIS-NN's kernels,
# counted only if they gave that frame's golden heat map.
if [ "$(field conv_matched)" != 1 ]; then
    echo "mcu-check: FAILED: the detector's convolutions alone did not give the golden heat map (digest $(field conv_digest))" >&2
    exit 1
fi
detector_conv_instructions="$(awk -v c="$calibration" -v n="$(field detect_repeats)" -v d="$(field systick_convs)" \
    'BEGIN { printf "%.0f", d * (2000000 / c) / n }')"
detector_ram=$(($(field detector_scratch) + $(field stack_detect)))
detector_blob_bytes="$(stat -c %s "$repo/policies/detector.tfdet")"
general_blob_bytes="$(stat -c %s "$repo/policies/general.tfdqn")"
awk -v i="$detector_instructions" -v m="$detector_macs" -v s="$(field detector_side)" -v r="$detector_ram" \
    -v b="$detector_blob_bytes" -v g="$general_blob_bytes" 'BEGIN {
    printf "mcu-check: detector, a %d x %d network input: %.0f instructions a frame (%.2f per MAC, %d MACs), %.1f frames/s at 168 MHz at one instruction a cycle; RAM %d bytes (scratch and stack); blob %d bytes, with general.tfdqn %d bytes of flash\n", s, s, i, i / m, m, 168e6 / i, r, b, b + g
}'
awk -v c="$detector_conv_instructions" -v m="$detector_macs" 'BEGIN {
    printf "mcu-check: the detector'"'"'s convolutions alone: %.0f instructions (%.2f per MAC)\n", c, c / m
}'

if [ -n "$json_out" ]; then
    cat >"$json_out" <<JSON
{
  "target": "$triple",
  "board": "qemu-system-arm -machine mps2-an386 -icount shift=0",
  "golden_vectors_matched": ${golden%/*},
  "golden_vectors": ${golden#*/},
  "decide_flash_bytes": $decide_flash,
  "decide_static_ram_bytes": $decide_ram,
  "firmware_flash_bytes": $firmware_flash,
  "firmware_static_ram_bytes": $firmware_ram,
  "check_flash_bytes": $check_flash,
  "blob_bytes": $blob_bytes,
  "stack_load_bytes": $(field stack_load),
  "stack_step_bytes": $(field stack_step),
  "agent_bytes": $(field agent_bytes),
  "perception_bytes": $(field perception_bytes),
  "decision_ram_bytes": $decision_ram,
  "macs": $macs,
  "infer_instructions": $infer_instructions,
  "infer_instructions_per_mac": $(awk -v i="$infer_instructions" -v m="$macs" 'BEGIN { printf "%.4f", i / m }'),
  "step_instructions": $step_instructions,
  "step_us_at_168_mhz_one_instruction_a_cycle": $(awk -v s="$step_instructions" 'BEGIN { printf "%.1f", s / 168 }'),
  "belief_digest": "$mcu_belief",
  "belief_particles": $particles,
  "belief_bytes": $(field belief_bytes),
  "stack_belief_bytes": $(field stack_belief),
  "belief_ram_bytes": $belief_ram,
  "belief_instructions": $belief_instructions,
  "belief_instructions_per_particle": $(awk -v b="$belief_instructions" -v p="$particles" 'BEGIN { printf "%.2f", b / p }'),
  "tick_with_belief_instructions": $(awk -v b="$belief_instructions" -v s="$step_instructions" 'BEGIN { printf "%.0f", b + s }'),
  "tick_with_belief_ram_bytes": $((belief_ram + decision_ram)),
  "detector_golden_frames_matched": ${detector%/*},
  "detector_golden_frames": ${detector#*/},
  "detector_input_side": $(field detector_side),
  "detector_macs": $detector_macs,
  "detector_instructions": $detector_instructions,
  "detector_instructions_per_mac": $(awk -v i="$detector_instructions" -v m="$detector_macs" 'BEGIN { printf "%.4f", i / m }'),
  "detector_conv_instructions": $detector_conv_instructions,
  "detector_conv_digest": "$(field conv_digest)",
  "detector_scratch_bytes": $(field detector_scratch),
  "stack_detect_bytes": $(field stack_detect),
  "detector_ram_bytes": $detector_ram,
  "detector_blob_bytes": $detector_blob_bytes,
  "detector_and_general_blob_bytes": $((detector_blob_bytes + general_blob_bytes))
}
JSON
    echo "mcu-check: figures written to $json_out"
fi
echo "mcu-check: ok"
