/* On-target check of the C policy against the actions torch computed at export time. */
#include <math.h>

#include "torchquad_policy.h"
#include "torchquad_policy_test_vectors.h"

int torchquad_policy_selftest(float tol) {
    int k, i, failures = 0;
    float action[TORCHQUAD_POLICY_ACTION_DIM];
    for (k = 0; k < TQ_NUM_TEST_VECTORS; ++k) {
        torchquad_policy(tq_test_obs + k * TORCHQUAD_POLICY_OBS_DIM, action);
        for (i = 0; i < TORCHQUAD_POLICY_ACTION_DIM; ++i) {
            float err = fabsf(action[i] - tq_test_action[k * TORCHQUAD_POLICY_ACTION_DIM + i]);
            if (!(err <= tol)) {
                ++failures;
                break;
            }
        }
    }
    return failures;
}
