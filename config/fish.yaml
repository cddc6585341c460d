# Fish body, tail and water: every physical constant of the planar model (paper eqs. 1-14).
# Each entry: value, unit, why (paper value, or "calibrated: ..." with the reason).
# Calibration targets (SPEC section 2): 0.40-0.50 m/s at 1.3-1.5 Hz with lambda = 0, kappa = 1,
# narrowed to the paper's Fig. 9 (0.47 +- 0.02 m/s at 1.46 +- 0.05 Hz, `robofish swim`: 0.475 m/s at
# 1.464 Hz); joints +-18 / +-22 deg when swimming straight and always inside the mechanical limit
# (joints.angle_limit); >= 0.55 m/s at the largest kappa; a 150 deg turn costs a few seconds.
geometry:
  body_length:      {value: 0.14,  unit: m, why: "paper section 3: L_b = 0.14 m"}
  link1_length:     {value: 0.12,  unit: m, why: "paper section 3: L_1 = 0.12 m"}
  link2_length:     {value: 0.10,  unit: m, why: "paper section 3: L_2 = 0.10 m, caudal fin folded into link 2"}
  com_to_joint1:    {value: 0.07,  unit: m, why: "SPEC 2: joint 1 at the rear of the body; CoM at mid-body (symmetric hull)"}
  body_half_width:  {value: 0.025, unit: m, why: "calibrated: 5 cm wide hull; used only for the collision hull, not the dynamics"}
inertia:
  mass:             {value: 0.90,  unit: kg, why: "calibrated: neutrally buoyant 0.36 m fish (SPEC 2 prototype: m ~ 0.9 kg)"}
  added_mass_surge: {value: 0.09,  unit: kg, why: "calibrated: -X_udot ~ 0.1 m for a slender body moving along its axis"}
  added_mass_sway:  {value: 0.90,  unit: kg, why: "calibrated: -Y_vdot ~ m, strip theory for a laterally compressed hull"}
  yaw_inertia:      {value: 0.012, unit: kg m^2, why: "calibrated: rigid I_z of a 0.9 kg, 0.36 m fish ~ m L^2 / 12"}
  added_yaw_inertia: {value: 0.018, unit: kg m^2, why: "calibrated: -N_rdot; rigid + added = 0.03 kg m^2 sets the yaw recoil (SPEC 2)"}
damping:
  surge_linear:     {value: 0.05,  unit: kg/s,   why: "calibrated: small skin friction; top speed is set by tail kinematics"}
  surge_quadratic:  {value: 0.375, unit: kg/m,   why: "calibrated: open-loop swim 0.475 m/s (mean over 20 s from rest) at 1.46 Hz, the paper's Fig. 9 (~0.47 m/s); 0.5 rho C_D A with C_D ~ 0.19 on a 40 cm^2 streamlined frontal area"}
  sway_linear:      {value: 0.50,  unit: kg/s,   why: "calibrated: viscous cross-flow on the body"}
  sway_quadratic:   {value: 4.20,  unit: kg/m,   why: "calibrated: 0.5 rho C_D A with C_D ~ 1 on the 84 cm^2 body side"}
  yaw_linear:       {value: 0.002, unit: kg m^2/s, why: "calibrated: small viscous yaw damping of the hull"}
  yaw_quadratic:    {value: 0.004, unit: kg m^2,   why: "calibrated: cross-flow drag of the hull integrated over its length"}
tail:
  link1_area:       {value: 0.006, unit: m^2, why: "calibrated: 12 cm x 5 cm lateral area of the peduncle link"}
  link2_area:       {value: 0.015, unit: m^2, why: "calibrated: caudal link + fin lateral area (SPEC 2: ~0.015 m^2)"}
  normal_drag_coeff: {value: 1.80, unit: "1", why: "calibrated: flat plate broadside C_N ~ 1.8 (SPEC 2)"}
  tangential_drag_coeff: {value: 0.05, unit: "1", why: "calibrated: skin friction, C_T << C_N"}
water:
  density:          {value: 1000.0, unit: kg/m^3, why: "SPEC 2: rho = 1000 kg/m^3"}
integration:
  dt:               {value: 0.01,  unit: s, why: "paper 3.3: integration step 0.01 s; RK4 on the coupled fish + CPG state"}
joints:
  angle_limit:      {value: 40.0,  unit: deg, why: "decision (not in the paper): mechanical stop of each tail joint; the CPG's output theta_j = sat(delta_j y_j) approaches it smoothly and never reaches it (core/cpg.py)"}
  soft_knee:        {value: 30.0,  unit: deg, why: "decision: sat is the identity below this angle, above every straight-swimming amplitude (18 / 22 deg), so eq. 14 holds as written except in the hardest turns"}
joint_servo:
  time_constant:    {value: 0.05,  unit: s,   why: "the joint servo's position loop (core/actuator.py, every controller): first-order below the envelope, as the TD3-without-CPG baseline's servo always was"}
  angle_limit:      {value: 30.0,  unit: deg, why: "TD3-without-CPG baseline: joint command range (paper Fig. 6 shows saturation at a limit)"}
  speed_time_constant: {value: 0.01, unit: s, why: "decision: the torque-limited servo's speed loop (joint_actuator.envelope 2; core/actuator.py): the servo accelerates toward the position loop's speed within ~10 ms, a fifth of the position loop's time constant, so the pair behaves as the first-order servo above until the torque runs out; the CPG's commands come with their rates and accelerations as feed-forward, so a servo on its command stays on it"}
joint_actuator:
  # One servo per joint, for every controller (core/actuator.py). envelope 2: a torque-limited servo
  # integrated with the body, its torque the joint's whole load within its torque-speed envelope
  # (stall torque and no-load speed, linear between). Class: standard-size waterproof (IP67)
  # high-voltage digital servo, 25-35 kg cm, the drive class of 0.3-0.5 m two-joint robotic fish.
  # Figures: Savox SW-1210SG at 7.4 V, 0.13 s / 60 deg no-load (461 deg/s), 30 kg cm stall
  # (2.94 N m), as the maker is reported to publish them. An ASSUMPTION, not a checked datasheet
  # value: the stored pages searched name the SW1210SGP as an IP67 servo on an ROV
  # (docs.murexrobotics.com/elec/components/servos) without its figures. The published datasheets
  # found are of the stronger IP68 class: ROBOTIS Dynamixel XW540-T140-R, 6.9 N m stall and
  # 72 rev/min (432 deg/s) no-load at 12 V (emanual.robotis.com/docs/en/dxl/x/xw540-t140), and
  # XW540-T260-R, 9.5 N m and 40 rev/min (.../xw540-t260): the 2.94 N m figure is the weaker,
  # cheaper end of what drives such a tail, and ROBOTIS notes that a stall torque is the most a
  # servo reaches, above its continuous torque-speed curve. By envelope 1's estimate (the links'
  # drag with the body at rest) straight CPG swimming at 1.46 Hz asks joint 1 for 83 % of this
  # envelope, and 121 % of the weaker class's below (weak_servo); the whole load with the body
  # moving is lower (the torque-limited servo swims straight with either: docs/actuator.md).
  envelope:         {value: 2,     unit: "1",   why: "2: the torque-limited servo: each servo's torque is the whole load its joint carries (the links' drag with the body moving, their inertia, the reaction with the body, its own rotor) and never leaves the torque-speed envelope; the shipped policies are trained on it. 1: the envelope limits the joint speed against the links' drag with the body at rest, the torque only metered (a direct drive got 4.1 N m from this 2.94 N m servo). 0: no limit (the model before the actuator, bit for bit)"}
  stall_torque:     {value: 2.94,  unit: N m,   why: "SW-1210SG at 7.4 V: 30 kg cm stall torque, as quoted for the servo (not checked against a datasheet, see above)"}
  no_load_speed:    {value: 461.5, unit: deg/s, why: "SW-1210SG at 7.4 V: 0.13 s per 60 deg unloaded, as quoted (not checked against a datasheet)"}
  saturated_substeps: {value: 4,   unit: "1",   why: "decision: envelope 2 integrates a physics step in which a servo's torque reaches its knee in this many RK4 substeps (2.5 ms): a saturated joint's speed settles against its motor's line and the links' drag within a few ms, which a 10 ms RK4 step follows badly or not at all (RK4 is stable for |lambda| dt < 2.8)"}
  rotor_inertia:    {value: 3.65e-3, unit: kg m^2, why: "assumption (no servo datasheet gives it): each servo's motor rotor and gear train seen at its joint, from a mechanical time constant T_m = J w_0 / tau_s of 10 ms (5-20 ms for the small coreless and brushless DC motors inside such servos; T_m is the same seen through the gearbox): J = 0.010 s x 2.94 N m / 8.05 rad/s (link 1 and 2 themselves: 2.0e-3 and 1.7e-4 kg m^2 about their joints). A mass, not a torque: a weaker servo of the same frame (the stall-torque perturbation) keeps it. The torque-limited servo (envelope 2) accelerates it, its torque-speed line is its motor's torque; the joint meter counts it in every model"}
  speed_knee:       {value: 0.9,   unit: "1",   why: "decision: a demand below 0.9 of the envelope is not slowed at all (eq. 14 untouched); above, a smooth approach to the envelope (continuous slope, so RK4 keeps its order)"}
  link1_mass:       {value: 0.12,  unit: kg,    why: "decision: peduncle link with the joint-2 servo (~60-70 g) and its frame; used only by the joint-torque read-out (core/joint_load.py), the body dynamics lump it into fish.inertia.mass"}
  link2_mass:       {value: 0.05,  unit: kg,    why: "decision: caudal link and fin; joint-torque read-out only"}
weak_servo:
  # The weaker waterproof class, for an evaluation only (the robustness table's servo-weak-class
  # row; no policy is trained on it): Hitec HS-5646WP (IP67) at 7.4 V, 0.18 s / 60 deg and
  # 12.9 kg cm as quoted (0.20 s and 11.3 kg cm at 6 V); not checked against a datasheet.
  stall_torque:     {value: 1.265, unit: N m,   why: "HS-5646WP at 7.4 V: 12.9 kg cm stall torque, as quoted (an assumption, like the strong servo's)"}
  no_load_speed:    {value: 333.3, unit: deg/s, why: "HS-5646WP at 7.4 V: 0.18 s per 60 deg unloaded, as quoted"}
