# Lamprey CPG (paper eqs. 14-21, 29): one oscillator per joint, left (L) and right (R) halves,
# CIN, LIN, MN leaky integrators with time constant tau, EIN algebraic (eq. 17).
# Connectivity (weights are dimensionless, "normalised" as the paper asks):
#   EIN_i = A / (1 + exp(CIN_contra)) - A/2                           (eq. 17)
#   tau CIN_i' = -CIN_i + w_ein_cin EIN_i - w_lin_cin LIN_i            (eq. 15: excitation + delayed self-inhibition)
#   tau LIN_i' = -LIN_i + w_ein_lin EIN_i + [j=2] k_c A/2 (w_LR LIN1_i/LIN_ref - w_RL EIN1_i/(A/2))   (eq. 16 + eq. 20)
#   tau MN_i'  = -MN_i + beta A + w_ein_mn EIN_i + w_sn_mn SN_i        (eq. 18, SN of the same side excites its MN)
#   y_j = max(MN_L, 0) - max(MN_R, 0); theta_j = delta_j y_j           (eqs. 19, 14)
# (w_LR, w_RL) = (alpha, gamma) / (alpha + gamma): the excitatory LIN->LIN and inhibitory EIN->LIN
# intersegmental synapses of eq. 20; their ratio sets the phase lag of joint 2 behind joint 1.
oscillator:
  tau:          {value: 0.105, unit: s,   why: "calibrated: limit-cycle frequency = 0.1537 / tau -> 1.46 Hz at kappa = 1, the paper's Fig. 9 (~1.46 Hz)"}
  amplitude_A:  {value: 20.0,  unit: deg, why: "paper eq. 17: A = 20 deg (EIN and MN potentials are in degree units)"}
  beta:         {value: 0.05,  unit: "1", why: "calibrated: MN offset beta A = 1 keeps both MNs above 0 so y_j is smooth"}
  w_ein_cin:    {value: 0.60,  unit: "1", why: "calibrated: loop gain w A/4 = 3 > 2 makes the half-centre unstable -> limit cycle"}
  w_lin_cin:    {value: 1.00,  unit: "1", why: "calibrated: delayed self-inhibition; too strong kills the cycle (SPEC 3)"}
  w_ein_lin:    {value: 0.60,  unit: "1", why: "calibrated: drives the LIN so LIN lags CIN by ~45 deg"}
  w_ein_mn:     {value: 0.10,  unit: "1", why: "paper 2.2: projection from EIN to MN scaled to 0.1"}
  w_sn_mn:      {value: 0.12,  unit: "1", why: "calibrated: SN -> MN gain; lambda = 3 shifts theta_1 by ~15 deg"}
coupling:
  alpha:        {value: 0.40,  unit: "1", why: "calibrated: alpha/(alpha+gamma) = 0.4 gives ~53 deg lag of joint 2 (carangiform wave)"}
  gamma:        {value: 0.60,  unit: "1", why: "calibrated: see alpha; lag is independent of tau and kappa"}
  k_c:          {value: 0.30,  unit: "1", why: "calibrated: intersegmental strength; locks joint 2 within ~2 cycles, lag independent of k_c"}
  lin_ref:      {value: 4.2,   unit: deg, why: "calibrated: LIN limit-cycle amplitude, normalises the LIN->LIN synapse"}
output:
  delta:        {value: [0.2240, 0.2480], unit: rad per unit, why: "calibrated: eq. 14 gains, |theta_1| ~ 18 deg, |theta_2| ~ 22 deg at lambda = 0"}
sensory:
  tau_res:      {value: 0.1095, unit: s,  why: "paper 2.3: tau_res = 0.1095 s"}
  tau_rec:      {value: 0.40,   unit: s,  why: "paper 2.3: tau_rec = 0.4 s"}
  rho:          {value: 2.0,    unit: "1", why: "paper 2.3: rho = 2"}
  threshold:    {value: 0.05,   unit: "1", why: "decision: Omega; a small dead band so noise in lambda near 0 does not fire the SNs"}
initial:
  cin_left:     {value: 0.5,    unit: deg, why: "paper 2.2: asymmetric initialisation starts the rhythm"}
estimators:
  tail_speed_filter_tau: {value: 0.20, unit: s, why: "decision: low-pass of the lateral tail-tip speed (obs and energy proxy)"}
  beat_estimator_tau:    {value: 0.70, unit: s, why: "decision: each of two cascaded low-pass stages of the running mean/variance behind f_hat, A_hat (ripple < 1 %)"}
  tail_mean_tau:         {value: 2.00, unit: s, why: "decision: running mean of the tail-tip position (the bias centre); slow so its lag barely biases f_hat (< 0.3 %)"}
