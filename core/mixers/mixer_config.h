// MixerConfig: the value-factorisation mixer (RunConfig.mixer).
#ifndef CADP_CORE_MIXERS_MIXER_CONFIG_H_
#define CADP_CORE_MIXERS_MIXER_CONFIG_H_

namespace cadp {

enum class MixerKind {
  kNone,   // IQL: per-agent TD losses
  kVdn,    // Q_tot = sum_i Q_i
  kQmix,   // monotonic hypernetwork mixing (PyMARL)
  kQplex,  // DMAQ with Qatten weights (QPLEX)
};

struct MixerConfig {
  MixerKind kind = MixerKind::kQmix;
  int embed_dim = 32;       // QMIX mixing_embed_dim; QPLEX's too
  int hypernet_layers = 1;  // 1: PyMARL's single-layer hypernetworks; 2: PyMARL2's
  int hypernet_embed = 64;  // hidden size of two-layer hypernetworks
  // QPLEX (cadp-reference section 4.3; defaults as the authors' dmaq_qatten config).
  int qplex_attention_heads = 4;
  int qplex_attention_embed = 64;
  int qplex_adv_hypernet_layers = 3;
  bool qplex_weighted_head = true;
};

}  // namespace cadp

#endif  // CADP_CORE_MIXERS_MIXER_CONFIG_H_
