# Water currents (paper Table 8). A current flows *toward* world angle `direction`.
# Kinds: none, constant, gust (two Gaussian pulses on a base speed), sine (slowly varying speed).
gust:
  pulse1_time:  {value: 8.0,  unit: s, why: "decision: first pulse well after the start transient (paper gives no times)"}
  pulse2_time:  {value: 18.0, unit: s, why: "decision: second pulse 10 s later, both inside the 30 s episode"}
  pulse_width:  {value: 0.75, unit: s, why: "decision: Gaussian sigma; 'short-duration, high-intensity' pulses (paper 3.4)"}
  peak_gain:    {value: 0.8,  unit: "1", why: "paper Table 8: peak speed U (1 + 0.8 A_g)"}
station_constant:
  speed_range:     {value: [0.25, 0.35], unit: m/s, why: "paper Table 8: constant current speed"}
  direction_range: {value: [-15.0, 15.0], unit: deg, why: "paper Table 8: +-15 deg about head-on"}
  heading_range:   {value: [-10.0, 10.0], unit: deg, why: "paper Table 8: initial heading"}
station_gust:
  speed_range:     {value: [0.29, 0.31], unit: m/s, why: "paper Table 8: gust base speed"}
  direction_range: {value: [-20.0, 20.0], unit: deg, why: "paper Table 8: gust direction"}
  heading_range:   {value: [-3.0, 3.0], unit: deg, why: "paper Table 8: initial heading"}
  amplitude_range: {value: [0.88, 1.12], unit: "1", why: "paper Table 8: A_g"}
  phase_shift_range: {value: [-0.38, 0.38], unit: s, why: "paper Table 8: pulse phase shift"}
sine:
  relative_amplitude: {value: 0.3, unit: "1", why: "decision: time-varying example current, U (1 + a sin(2 pi f t + phi))"}
  frequency:          {value: 0.1, unit: Hz,  why: "decision: a slow 10 s tidal-like period"}
# Training scenarios with water (`robofish train --train-currents NAME` reads train_NAME).
# Per training episode: with `probability` a constant current at an angle to that episode's start-target line,
# otherwise still water. Evaluation protocols draw their own currents (protocols.yaml).
train_cross:
  probability:  {value: 0.75, unit: "1", why: "decision: a quarter of the training episodes in still water, so the still-water swim stays in the replay buffer"}
  speed_range:  {value: [0.05, 0.25], unit: m/s, why: "decision: wider than target-current's 0.10-0.20 m/s on both ends, so its currents lie inside what training saw"}
  angle_range:  {value: [0.0, 180.0], unit: deg, why: "decision: any angle to the start-target line, either side (following, cross and head-on water), not only target-current's 60-120 deg, so the policy does not learn one protocol's geometry"}
