# The three tasks: modulation (eqs. 24-29), observations (30-31), rewards (32-35, Table A1),
# termination, and the training scenario distributions. Every term the paper names but does not
# define is defined here, with its unit.
control:
  period:        {value: 0.10, unit: s, why: "decision: policy at 10 Hz = 10 physics steps; 300 decisions per 30 s episode"}
  episode_time:  {value: 30.0, unit: s, why: "paper 3.1: maximum episode duration 30 s"}
modulation:
  lambda_max_target:   {value: 4.5, unit: "1", why: "calibrated: the obstacle task's value (the paper's traces reach +-4.5); 3.0 left the benchmark's stretch at 1.20 against the paper's 1.139, 4.5 gives 1.14 (largest |theta| 36 deg, within fish.joints.angle_limit)"}
  lambda_max_obstacle: {value: 4.5, unit: "1", why: "decision: 'turning authority expanded' for obstacles (paper 2.4); traces reach +-4.5"}
  lambda_max_station:  {value: 6.0, unit: "1", why: "decision: lambda_max tanh(a) with |a| <= 1 reaches +-4.57, the range of paper Fig. 14"}
  dlambda_max:         {value: 0.5, unit: "1 per control step", why: "decision: rate limit of eq. 26; full swing in ~1.2 s, matching SN response"}
  k_f:                 {value: 0.55, unit: "1", why: "decision: kappa = 1 + k_f tanh(a) in [0.58, 1.42] (eq. 28): 0.8-2.0 Hz; top speed ~0.6 m/s beats 0.35 m/s currents"}
observation:
  # Eq. 30 entries are divided by these scales (normalisation is allowed, SPEC 5).
  speed_scale:     {value: 0.5, unit: m/s, why: "decision: u, v and y_dot_tail of order 1"}
  yaw_rate_scale:  {value: 2.0, unit: rad/s, why: "decision: r of order 1"}
  distance_scale:  {value: 7.0, unit: m, why: "decision: farthest training target"}
  frequency_scale: {value: 2.0, unit: Hz, why: "decision: f_hat of order 1"}
  amplitude_scale: {value: 0.1, unit: m, why: "decision: A_hat of order 1 (paper: amplitude reaches 0.09 m)"}
success:
  goal_radius:     {value: 0.15, unit: m, why: "paper 3.1: target radius r_g = 0.15 m"}
  station_radius:  {value: 0.25, unit: m, why: "paper 3.4: station keeping region radius 0.25 m"}
early_stop:
  # A training aid only: evaluation never stops early (an early stop there counts as failure).
  window:          {value: 8.0, unit: s, why: "decision: no progress window ('no significant progress', paper 2.4)"}
  min_progress:    {value: 0.3, unit: m, why: "decision: best distance must improve by this much per window"}
  station_max_distance: {value: 1.5, unit: m, why: "decision: station keeping episode is hopeless beyond 6 station radii"}
reward_target:     # eq. 32, Table A1 task 1
  w_d:       {value: 2.00,  unit: "1/m", why: "Table A1: distance-progress weight (d_{k-1} - d_k per control step)"}
  w_h:       {value: 1.00,  unit: "1", why: "Table A1: heading alignment cos(e_psi)"}
  w_v:       {value: 0.85,  unit: "s/m", why: "Table A1: v_p = world-frame velocity projected on the unit vector to the target"}
  w_s:       {value: 0.50,  unit: "s^2/m^2", why: "Table A1: sway penalty v^2"}
  w_r:       {value: 0.10,  unit: "s^2", why: "Table A1: yaw-rate penalty r^2"}
  w_lambda:  {value: 0.015, unit: "1", why: "Table A1: CPG bias penalty lambda^2"}
  w_dlambda: {value: 0.060, unit: "1", why: "Table A1: CPG bias-rate penalty (lambda_k - lambda_{k-1})^2"}
  w_e:       {value: 0.020, unit: "s^2/m^2", why: "Table A1: tail energy y_dot_tail^2"}
  w_t:       {value: 0.020, unit: "1", why: "Table A1: per-step time penalty"}
  R_g:       {value: 50.0,  unit: "1", why: "Table A1: target-reaching reward"}
reward_obstacle:   # eq. 33 = eq. 32 with task-2 weights + safety terms, Table A1 task 2
  w_d:       {value: 2.00,  unit: "1/m", why: "Table A1"}
  w_h:       {value: 1.30,  unit: "1", why: "Table A1"}
  w_v:       {value: 1.00,  unit: "s/m", why: "Table A1"}
  w_s:       {value: 0.50,  unit: "s^2/m^2", why: "Table A1"}
  w_r:       {value: 0.10,  unit: "s^2", why: "Table A1"}
  w_lambda:  {value: 0.010, unit: "1", why: "Table A1"}
  w_dlambda: {value: 0.040, unit: "1", why: "Table A1"}
  w_e:       {value: 0.020, unit: "s^2/m^2", why: "Table A1"}
  w_t:       {value: 0.020, unit: "1", why: "Table A1"}
  R_g:       {value: 50.0,  unit: "1", why: "decision: Table A1 leaves task 2's R_g blank; the goal reward of task 1 is kept"}
  w_f:       {value: 0.80,  unit: "1", why: "Table A1: free-space direction cos(e_free), eq. 34"}
  w_0:       {value: 0.40,  unit: "1", why: "Table A1: obstacle approach max(cos(e_obs), 0) rho_k"}
  w_n:       {value: 1.60,  unit: "1", why: "Table A1: near-obstacle penalty eta_k"}
  w_c:       {value: 0.80,  unit: "1/m", why: "Table A1: clearance recovery Delta d_min^+"}
  R_cp:      {value: 15.0,  unit: "1", why: "Table A1: safe-pass reward, once per obstacle (event C_k)"}
  R_coll:    {value: -200.0, unit: "1", why: "Table A1: collision penalty (signed)"}
  repulsion_gain:  {value: 0.05, unit: "m", why: "decision: beta of eq. 34, repulsion of obstacle i ~ beta / (d_clr + eps)^2"}
  repulsion_eps:   {value: 0.05, unit: m, why: "decision: epsilon of eq. 34"}
  proximity_range: {value: 1.0,  unit: m, why: "decision: rho_k = max(0, 1 - d_clr / proximity_range)"}
  near_range:      {value: 0.8,  unit: m, why: "calibrated: eta_k = max(0, 1 - d_clr / near_range)^2; 0.4 m let the policy pass circles at 0.29 m (centre of mass) against the paper's 0.551 m, 0.8 m asks for the paper's margin"}
  safe_pass_clearance: {value: 0.10, unit: m, why: "decision: C_k fires once per obstacle when it falls behind with d_clr > this all along"}
  collision_clearance: {value: 0.0, unit: m, why: "decision: d_coll; clearance is measured from the fish's hull (nose, body, tail), so touching = 0"}
reward_station:    # eq. 35, Table A1 task 3
  w_app:     {value: 1.00, unit: "1/m", why: "Table A1: approach reward (d_{k-1} - d_k)"}
  w_dist:    {value: 4.00, unit: "1/m", why: "Table A1: station-centre distance penalty"}
  w_st:      {value: 2.00, unit: "1", why: "Table A1: stay-inside-region reward I(d <= station_radius)"}
  w_v:       {value: 0.10, unit: "s^2/m^2", why: "Table A1: speed penalty; speed over ground squared (under a current the fish must swim)"}
  w_r:       {value: 0.10, unit: "s^2", why: "Table A1"}
  w_e:       {value: 0.020, unit: "s^2/m^2", why: "Table A1"}
  w_t:       {value: 0.010, unit: "1", why: "Table A1"}
scenario_target:   # training distribution; the evaluation protocols draw their own
  distance_range:  {value: [3.0, 8.0], unit: m, why: "decision: covers the benchmark (4.5-6.5 m) and random-start distances (3-8 m)"}
  start_box:       {value: 2.0, unit: m, why: "decision: start position U[-2, 2]^2 half the time (random-start protocol), origin otherwise"}
scenario_obstacle:
  circle_radius_range: {value: [0.25, 0.50], unit: m, why: "paper 3.3: circle radius 0.25-0.50 m"}
  path_fraction_range: {value: [0.35, 0.65], unit: "1", why: "decision: circle centre along the start-target segment"}
  lateral_offset_range: {value: [-0.25, 0.25], unit: m, why: "decision: circle centre offset from the straight path, so it blocks it"}
  rect_probability: {value: 0.5, unit: "1", why: "decision: half the training episodes use the two-bar slalom of Table 7"}
scenario_station:
  gust_probability: {value: 0.5, unit: "1", why: "decision: one policy for both currents"}
