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

// Which per-agent weights w_i(s) QPLEX uses in Q_i' = w_i Q_i + v_i (the dueling part, DMAQ's
// lambda_i(s, u) attention, is the same in both).
enum class QplexWeights {
  kQatten,   // the CADP authors' dmaq_qatten: w = sum of Qatten heads, v = V(s)/N
  kGeneral,  // the QPLEX paper's general DMAQer (mixer "dmaq"): w = |hyper_w_final(s)|, v = V(s)
};

struct MixerConfig {
  MixerKind kind = MixerKind::kQmix;
  int embed_dim = 32;       // QMIX mixing_embed_dim; QPLEX's too
  int hypernet_layers = 1;  // 1: PyMARL's single-layer hypernetworks; 2: PyMARL2's
  int hypernet_embed = 64;  // hidden size of two-layer hypernetworks
  // QPLEX (cadp-reference section 4.3; defaults as the CADP authors' QPLEX_CADP.yaml, mixer
  // dmaq_qatten). The QPLEX paper's general configuration (its qplex.yaml, used by the matrix-game
  // test) is qplex_weights kGeneral, qplex_adv_hypernet_layers 3, qplex_num_kernel 10,
  // qplex_weighted_head true.
  QplexWeights qplex_weights = QplexWeights::kQatten;
  int qplex_attention_heads = 4;  // Qatten n_head
  // Hidden width of the Qatten selectors and hyper_w_head (the authors' hypernet_embed).
  int qplex_attention_embed = 64;
  int qplex_adv_hypernet_layers = 1;  // 1, 2 or 3 layers in each DMAQ_SI_Weight extractor
  int qplex_adv_hypernet_embed = 64;
  int qplex_num_kernel = 4;
  // Qatten: |hyper_w_head(s)| weights the heads; general: Q_i' = w_i Q_i + v_i (else Q_i).
  bool qplex_weighted_head = false;
  bool qplex_state_bias = true;          // Qatten: V(s) (else 0)
  double qplex_attend_reg_coef = 0.001;  // Qatten: coef * sum_heads mean(logit^2) joins the loss
};

}  // namespace cadp

#endif  // CADP_CORE_MIXERS_MIXER_CONFIG_H_
