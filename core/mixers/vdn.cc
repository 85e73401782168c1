#include "core/mixers/vdn.h"

#include "core/mixers/registry.h"

namespace cadp {

CADP_REGISTER_MIXER(vdn, MixerType{
    .name = "vdn",
    .description = "VDN: Q_tot = sum_i Q_i (Sunehag et al., 2018); no parameters",
    .make_float = MakeMixerOf<VdnMixer, float>,
    .make_double = MakeMixerOf<VdnMixer, double>,
})

// IQL: no mixer; the learner trains each agent on its own TD loss.
CADP_REGISTER_MIXER(none, MixerType{
    .name = "none",
    .description = "no mixer (IQL): each agent's own TD loss",
})

}  // namespace cadp
