/* The shipped detector's convolutions, and the default network's forward
   pass, through CMSIS-NN's int8 kernels on the Cortex-M4F, counted the way
   runtime/mcu/check.sh counts tfdqn's (SysTick under qemu -icount shift=0,
   calibrated by a two-instruction loop). The layers and inputs come from
   tools/examples/detector_c_header.rs and policy_c_header.rs; the heat map
   must equal the one the host computed, byte for byte, and each timed
   observation's move the host's, or the image fails. bench.sh builds and
   runs it. Prints key=value lines:
     systick_2m_instructions   the calibration loop's ticks
     repeats                   runs timed of each pass
     systick_convolve_s8       arm_convolve_s8 for every layer
     systick_wrapper_s8        arm_convolve_wrapper_s8 (CMSIS-NN's own
                               choice of kernel per layer)
     exact_convolve_s8, exact_wrapper_s8   1 when the heat map matched
     buffer_bytes              the largest im2col buffer asked for
     dense_repeats, systick_dense   forward passes timed (the timed
                               observations in turn), and their ticks:
                               roundf quantisation of the input,
                               arm_fully_connected_per_channel_s8 for each
                               layer, the argmax
     dense_moves_matched       timed observations whose move is the host's */
#include <stdint.h>
#include <string.h>

#include "arm_nnfunctions.h"
#include "detector_layers.h"
#include "policy_layers.h"

#include <math.h>

void put(const char *s);
void put_u32(const char *key, uint32_t v);

#define SYST_CSR (*(volatile uint32_t *)0xE000E010)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018)

#define REPEATS 4
#define BUFFER_BYTES 8192

static int8_t ping[LARGEST_ACTIVATION];
static int8_t pong[LARGEST_ACTIVATION];
static int16_t buffer[BUFFER_BYTES / 2];
static int32_t buffer_bytes;

typedef arm_cmsis_nn_status (*pass_fn)(int wrapper);

static uint32_t start(void) {
    SYST_RVR = 0x00FFFFFF;
    SYST_CVR = 0;
    SYST_CSR = 5; /* enabled, the processor clock */
    return SYST_CVR;
}

static uint32_t stop(uint32_t from) {
    uint32_t to = SYST_CVR;
    SYST_CSR = 0;
    return (from - to) & 0x00FFFFFF;
}

/* One pass over the layers, ping-ponged as tfdqn's count does; returns the
   buffer the heat map is in (NULL on a kernel's error). */
static const int8_t *pass(int wrapper) {
    const int8_t *in = INPUT;
    int side = INPUT_SIDE;
    for (int i = 0; i < N_LAYERS; i++) {
        const struct layer *l = &LAYERS[i];
        int8_t *out = (i % 2 == 0) ? ping : pong;
        int out_side = (side + l->stride - 1) / l->stride;
        cmsis_nn_conv_params conv = {
            .input_offset = -l->zp_in,
            .output_offset = l->zp_out,
            .stride = {l->stride, l->stride},
            .padding = {l->kernel / 2, l->kernel / 2},
            .dilation = {1, 1},
            .activation = {l->relu ? l->zp_out : -128, 127},
        };
        cmsis_nn_per_channel_quant_params quant = {l->m, l->s};
        cmsis_nn_dims input = {1, side, side, l->in_ch};
        cmsis_nn_dims filter = {l->out_ch, l->kernel, l->kernel, l->in_ch};
        cmsis_nn_dims bias = {1, 1, 1, l->out_ch};
        cmsis_nn_dims output = {1, out_side, out_side, l->out_ch};
        int32_t need = wrapper ? arm_convolve_wrapper_s8_get_buffer_size(&conv, &input, &filter, &output)
                               : arm_convolve_s8_get_buffer_size(&input, &filter);
        if (need > buffer_bytes) {
            buffer_bytes = need;
        }
        if (need > BUFFER_BYTES) {
            return 0;
        }
        cmsis_nn_context ctx = {buffer, need};
        arm_cmsis_nn_status st =
            wrapper ? arm_convolve_wrapper_s8(&ctx, &conv, &quant, &input, in, &filter, l->w, &bias, l->b,
                                              &output, out)
                    : arm_convolve_s8(&ctx, &conv, &quant, &input, in, &filter, l->w, &bias, l->b, 0,
                                      &output, out);
        if (st != ARM_CMSIS_NN_SUCCESS) {
            return 0;
        }
        in = out;
        side = out_side;
    }
    return in;
}

static uint32_t timed(int wrapper, int *exact) {
    const int8_t *heat = 0;
    uint32_t t = start();
    for (int r = 0; r < REPEATS; r++) {
        heat = pass(wrapper);
    }
    uint32_t ticks = stop(t);
    *exact = heat != 0 && memcmp(heat, EXPECTED, sizeof EXPECTED) == 0;
    return ticks;
}

#define DENSE_REPEATS 1024

static int8_t dense_a[WIDEST];
static int8_t dense_b[WIDEST];

/* One decision: the input quantised as TFLM's quantize op does (roundf,
   then the zero point, saturated), the layers, the argmax (ties to the
   lowest, as tfdqn's). */
static int decide(const float *obs) {
    for (int i = 0; i < N_IN; i++) {
        int32_t q = (int32_t)roundf(obs[i] / IN_SCALE[i]) + IN_ZP[i];
        dense_a[i] = (int8_t)(q < -128 ? -128 : q > 127 ? 127 : q);
    }
    const int8_t *in = dense_a;
    int in_zp = 0; /* the first layer's zero points are in its biases */
    for (int i = 0; i < N_DENSE; i++) {
        const struct dense *l = &DENSE[i];
        int8_t *out = in == dense_a ? dense_b : dense_a;
        cmsis_nn_fc_params fc = {
            .input_offset = -in_zp,
            .filter_offset = 0,
            .output_offset = l->zp_out,
            .activation = {l->relu ? l->zp_out : -128, 127},
        };
        cmsis_nn_per_channel_quant_params quant = {l->m, l->s};
        cmsis_nn_dims input = {1, 1, 1, l->in};
        cmsis_nn_dims filter = {l->in, 1, 1, l->out};
        cmsis_nn_dims bias = {1, 1, 1, l->out};
        cmsis_nn_dims output = {1, 1, 1, l->out};
        cmsis_nn_context ctx = {0, 0};
        if (arm_fully_connected_per_channel_s8(&ctx, &fc, &quant, &input, in, &filter, l->w, &bias, l->b,
                                               &output, out) != ARM_CMSIS_NN_SUCCESS) {
            return -1;
        }
        in = out;
        in_zp = l->zp_out;
    }
    int best = 0;
    for (int i = 1; i < DENSE[N_DENSE - 1].out; i++) {
        if (in[i] > in[best]) {
            best = i;
        }
    }
    return best;
}

int main(void) {
    int exact_plain = 0, exact_wrapper = 0;
    uint32_t plain = timed(0, &exact_plain);
    uint32_t wrapped = timed(1, &exact_wrapper);
    uint32_t matched = 0;
    for (int k = 0; k < N_TIMED; k++) {
        matched += decide(&OBS[k * N_IN]) == BEST[k];
    }
    volatile int sink = 0;
    uint32_t td = start();
    for (int r = 0; r < DENSE_REPEATS; r++) {
        sink += decide(&OBS[(r % N_TIMED) * N_IN]);
    }
    uint32_t dense = stop(td);
    (void)sink;
    uint32_t t = start();
    uint32_t n = 1000000;
    __asm__ volatile("1: subs %0, %0, #1\n bne 1b" : "+r"(n) : : "cc");
    uint32_t calibration = stop(t);
    put_u32("systick_2m_instructions", calibration);
    put_u32("repeats", REPEATS);
    put_u32("macs", MACS);
    put_u32("systick_convolve_s8", plain);
    put_u32("systick_wrapper_s8", wrapped);
    put_u32("exact_convolve_s8", (uint32_t)exact_plain);
    put_u32("exact_wrapper_s8", (uint32_t)exact_wrapper);
    put_u32("buffer_bytes", (uint32_t)buffer_bytes);
    put_u32("dense_macs", DENSE_MACS);
    put_u32("dense_repeats", DENSE_REPEATS);
    put_u32("systick_dense", dense);
    put_u32("dense_moves_matched", matched);
    put_u32("dense_moves", N_TIMED);
    return exact_plain && exact_wrapper && matched == N_TIMED ? 0 : 1;
}
