/* Generic MLP evaluator for a torchquad policy exported by recipes.export.
 * The network (any depth, ReLU / ELU / Tanh) lives in torchquad_policy_weights.h. */
#include <math.h>

#include "torchquad_policy.h"
#include "torchquad_policy_weights.h"

#if TQ_MAX_WIDTH < TORCHQUAD_POLICY_OBS_DIM
#error "TQ_MAX_WIDTH must hold the observation"
#endif

static float tq_clampf(float x, float lo, float hi) {
    return x < lo ? lo : (x > hi ? hi : x);
}

static float tq_activate(float x, int activation, float alpha) {
    switch (activation) {
        case 1: return x > 0.0f ? x : 0.0f;                    /* ReLU */
        case 2: return x > 0.0f ? x : alpha * expm1f(x);        /* ELU */
        case 3: return tanhf(x);                                /* Tanh */
        default: return x;
    }
}

void torchquad_policy(const float obs[TORCHQUAD_POLICY_OBS_DIM], float action[TORCHQUAD_POLICY_ACTION_DIM]) {
    static float buffer_a[TQ_MAX_WIDTH];
    static float buffer_b[TQ_MAX_WIDTH];
    float *src = buffer_a;
    float *dst = buffer_b;
    int layer, i, o;

    for (i = 0; i < TORCHQUAD_POLICY_OBS_DIM; ++i) {
        float x = obs[i];
#if TQ_GOAL_LOG
        if (i >= 9 && i < 12) {
            /* log-scaled goal vector (the policy's GoalLogFeatures) */
            const float m = log1pf(fabsf(x) * TQ_GOAL_LOG_INV_SCALE);
            x = x < 0.0f ? -m : (x > 0.0f ? m : 0.0f);
        }
#endif
#if TQ_INPUT_CLAMP
        /* the observation normaliser's clip, in feature units (normalisation is folded into layer 0) */
        x = tq_clampf(x, tq_input_lo[i], tq_input_hi[i]);
#endif
        src[i] = x;
    }
    for (layer = 0; layer < TQ_NUM_LAYERS; ++layer) {
        const float *w = tq_weight[layer];
        const float *b = tq_bias[layer];
        const int n_in = tq_in_features[layer];
        const int n_out = tq_out_features[layer];
        float *tmp;
        for (o = 0; o < n_out; ++o) {
            const float *row = w + o * n_in;
            float acc = b[o];
            for (i = 0; i < n_in; ++i) {
                acc += row[i] * src[i];
            }
            dst[o] = tq_activate(acc, tq_activation[layer], tq_elu_alpha[layer]);
        }
        tmp = src;
        src = dst;
        dst = tmp;
    }
    for (i = 0; i < TORCHQUAD_POLICY_ACTION_DIM; ++i) {
        action[i] = tq_clampf(src[i], -TQ_OUTPUT_CLIP, TQ_OUTPUT_CLIP);
    }
}

void torchquad_policy_batch(const float *obs, float *action, int n) {
    int k;
    for (k = 0; k < n; ++k) {
        torchquad_policy(obs + k * TORCHQUAD_POLICY_OBS_DIM, action + k * TORCHQUAD_POLICY_ACTION_DIM);
    }
}
