/* sensor_noise.c - numpy's SeedSequence, PCG64 and Generator.standard_normal in portable C99
 * (see sensor_noise.h). 128-bit integers are pairs of 64-bit halves; every function names the
 * numpy code it mirrors (numpy/random/bit_generator.pyx, src/pcg64/pcg64.h and .c,
 * src/distributions/distributions.c). */
#include "sensor_noise.h"

#include <math.h>

#include "sensor_ziggurat.h"

/* SeedSequence's hash constants (bit_generator.pyx) */
#define SS_INIT_A 0x43b0d7e5u
#define SS_MULT_A 0x931e8875u
#define SS_INIT_B 0x8b51f9ddu
#define SS_MULT_B 0x58f38dedu
#define SS_MIX_MULT_L 0xca01f9ddu
#define SS_MIX_MULT_R 0x4973f715u
#define SS_POOL_SIZE 4

/* PCG_DEFAULT_MULTIPLIER_HIGH / _LOW (pcg64.h) */
#define PCG_MULT_HI UINT64_C(2549297995355413924)
#define PCG_MULT_LO UINT64_C(4865540595714422341)

/* SeedSequence's hashmix(value, hash_const): the multiplier advances with every call. */
static uint32_t ss_hashmix(uint32_t value, uint32_t *hash_const)
{
    value ^= *hash_const;
    *hash_const *= SS_MULT_A;
    value *= *hash_const;
    return value ^ (value >> 16);
}

/* SeedSequence's mix(x, y). */
static uint32_t ss_mix(uint32_t x, uint32_t y)
{
    uint32_t result = SS_MIX_MULT_L * x - SS_MIX_MULT_R * y;
    return result ^ (result >> 16);
}

/* SeedSequence([seed, channel]).generate_state(4, np.uint64): the entropy words are those of
 * _coerce_to_uint32_array (each integer as 32-bit words, lowest first, 0 as one word), mixed
 * into the pool by mix_entropy (at most 3 words: never more than the pool holds). */
static void ss_generate_state(uint64_t seed, uint32_t channel, uint64_t out[4])
{
    uint32_t entropy[3], pool[SS_POOL_SIZE], hash_const = SS_INIT_A;
    int n = 0, i, j;
    entropy[n++] = (uint32_t)seed;
    if (seed >> 32) entropy[n++] = (uint32_t)(seed >> 32);
    entropy[n++] = channel;
    for (i = 0; i < SS_POOL_SIZE; i++)
        pool[i] = ss_hashmix(i < n ? entropy[i] : 0u, &hash_const);
    for (i = 0; i < SS_POOL_SIZE; i++)
        for (j = 0; j < SS_POOL_SIZE; j++)
            if (i != j) pool[j] = ss_mix(pool[j], ss_hashmix(pool[i], &hash_const));
    /* generate_state: 8 uint32 words cycling over the pool, paired little-endian to uint64 */
    hash_const = SS_INIT_B;
    for (i = 0; i < 8; i++) {
        uint32_t w = pool[i % SS_POOL_SIZE] ^ hash_const;
        hash_const *= SS_MULT_B;
        w *= hash_const;
        w ^= w >> 16;
        if (i % 2 == 0) out[i / 2] = w;
        else out[i / 2] |= (uint64_t)w << 32;
    }
}

/* The full 128-bit product of two 64-bit words (_pcg_mult64 without intrinsics). */
static void mul_64x64(uint64_t a, uint64_t b, uint64_t *hi, uint64_t *lo)
{
    const uint64_t m32 = UINT64_C(0xffffffff);
    uint64_t a0 = a & m32, a1 = a >> 32, b0 = b & m32, b1 = b >> 32;
    uint64_t p00 = a0 * b0, p01 = a0 * b1, p10 = a1 * b0, p11 = a1 * b1;
    uint64_t mid = (p00 >> 32) + (p01 & m32) + (p10 & m32);
    *lo = (mid << 32) | (p00 & m32);
    *hi = p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
}

/* pcg_setseq_128_step_r: state = state * PCG_DEFAULT_MULTIPLIER_128 + inc (mod 2**128). */
static void pcg_step(SensorNoise *g)
{
    uint64_t hi, lo;
    mul_64x64(g->state_lo, PCG_MULT_LO, &hi, &lo);
    hi += g->state_hi * PCG_MULT_LO + g->state_lo * PCG_MULT_HI;
    g->state_lo = lo + g->inc_lo;
    g->state_hi = hi + g->inc_hi + (g->state_lo < lo);
}

/* pcg64_next64 = pcg_setseq_128_xsl_rr_64_random_r: step, then the XSL-RR output of the new
 * state (rotate high ^ low right by the top 6 bits). */
static uint64_t pcg_next64(SensorNoise *g)
{
    uint64_t x;
    unsigned rot;
    pcg_step(g);
    x = g->state_hi ^ g->state_lo;
    rot = (unsigned)(g->state_hi >> 58);
    return (x >> rot) | (x << ((64u - rot) & 63u));
}

/* next_double (bitgen's uint64 to double): the top 53 bits over 2**53, in [0, 1). */
static double pcg_next_double(SensorNoise *g)
{
    return (double)(pcg_next64(g) >> 11) * (1.0 / 9007199254740992.0);
}

/* PCG64's seeding: pcg64_set_seed(state, val, val + 2) of the four SeedSequence words, i.e.
 * pcg_setseq_128_srandom_r(initstate = val[0]:val[1], initseq = val[2]:val[3]). */
void sensor_noise_seed(SensorNoise *g, uint64_t seed, uint32_t channel)
{
    uint64_t val[4], lo;
    ss_generate_state(seed, channel, val);
    g->state_hi = g->state_lo = 0;
    g->inc_hi = (val[2] << 1) | (val[3] >> 63);
    g->inc_lo = (val[3] << 1) | 1u;
    pcg_step(g);
    lo = g->state_lo;
    g->state_lo += val[1];
    g->state_hi += val[0] + (g->state_lo < lo);
    pcg_step(g);
}

/* random_standard_normal: 8 bits pick the strip, 1 the sign, 52 the magnitude rabs; the fast
 * path inside the strip's rectangle, else the tail (strip 0) or the wedge test. */
double sensor_noise_normal(SensorNoise *g)
{
    for (;;) {
        uint64_t r = pcg_next64(g);
        int idx = (int)(r & 0xff);
        uint64_t rabs = (r >> 9) & UINT64_C(0x000fffffffffffff);
        double x = (double)rabs * sensor_zig_wi[idx];
        if ((r >> 8) & 1) x = -x;
        if (rabs < sensor_zig_ki[idx]) return x;
        if (idx == 0) {
            /* the tail beyond r: Marsaglia's exponential rejection, 1 - U against log(0) */
            for (;;) {
                double xx = -sensor_zig_inv_r * log1p(-pcg_next_double(g));
                double yy = -log1p(-pcg_next_double(g));
                if (yy + yy > xx * xx)
                    return ((rabs >> 8) & 1) ? -(sensor_zig_r + xx) : sensor_zig_r + xx;
            }
        }
        if ((sensor_zig_fi[idx - 1] - sensor_zig_fi[idx]) * pcg_next_double(g) + sensor_zig_fi[idx]
            < exp(-0.5 * x * x))
            return x;
    }
}
