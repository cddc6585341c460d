# Evaluation protocols (paper Tables 1, 5-9; SPEC 6). Every protocol is a seeded draw; another
# seed gives a fresh set from the same distribution. No early stop in evaluation.
target:
  episodes:        {value: 100, unit: "1", why: "paper Table 1: 100 targets"}
  distance_range:  {value: [4.5, 6.5], unit: m, why: "SPEC 6: targets at 4.5-6.5 m from the start"}
  # sectors: [bearing low, bearing high, count]; bearings from +x, counter-clockwise = left
  sectors:
    front:           {value: [-90.0, 90.0, 50], unit: "deg, deg, 1", why: "paper Table 1: front side"}
    near_rear_right: {value: [-135.0, -90.0, 15], unit: "deg, deg, 1", why: "paper Table 1"}
    near_rear_left:  {value: [90.0, 135.0, 15], unit: "deg, deg, 1", why: "paper Table 1"}
    deep_rear_right: {value: [-165.0, -135.0, 10], unit: "deg, deg, 1", why: "paper Table 1"}
    deep_rear_left:  {value: [135.0, 165.0, 10], unit: "deg, deg, 1", why: "paper Table 1"}
# Beyond the paper (kept apart from its tables): a benchmark on which learners can differ.
target_hard:
  episodes:        {value: 100, unit: "1", why: "decision: as many as the benchmark (the sector counts below)"}
  time_limit:      {value: 22.0, unit: s, why: "decision: 8 s less than the benchmark's 30 s; a straight 7 m swim at 0.47 m/s takes ~16 s"}
  distance_range:  {value: [6.0, 8.0], unit: m, why: "decision: beyond the benchmark's 4.5-6.5 m"}
  sectors:
    front:           {value: [-90.0, 90.0, 50], unit: "deg, deg, 1", why: "decision: the benchmark's sectors and counts"}
    near_rear_right: {value: [-135.0, -90.0, 15], unit: "deg, deg, 1", why: "as the benchmark"}
    near_rear_left:  {value: [90.0, 135.0, 15], unit: "deg, deg, 1", why: "as the benchmark"}
    deep_rear_right: {value: [-165.0, -135.0, 10], unit: "deg, deg, 1", why: "as the benchmark"}
    deep_rear_left:  {value: [135.0, 165.0, 10], unit: "deg, deg, 1", why: "as the benchmark"}
  current_speed_range: {value: [0.10, 0.20], unit: m/s, why: "decision: a cross-current of a fifth to two fifths of the swimming speed"}
  cross_angle_range:   {value: [60.0, 120.0], unit: deg, why: "decision: the flow's angle to the start-target line, either side (90 deg = straight across)"}
# Beyond the paper: the paper's own benchmark in cross-currents.
target_current:
  # the targets, sectors, noise seeds and 30 s limit are the benchmark's (protocols.target, the same draw for the
  # same seed), so target and target-current differ only in the water
  current_speed_range: {value: [0.10, 0.20], unit: m/s, why: "decision: target-hard's cross-currents (a fifth to two fifths of the swimming speed)"}
  cross_angle_range:   {value: [60.0, 120.0], unit: deg, why: "decision: target-hard's angles to the start-target line, either side"}
random_start:
  episodes:        {value: 50, unit: "1", why: "paper Table 5: 50 trials"}
  start_box:       {value: 2.0, unit: m, why: "paper Table 5: x0, y0 ~ U[-2, 2]"}
  heading_range:   {value: [-180.0, 180.0], unit: deg, why: "paper Table 5"}
  target:          {value: [5.5, 0.0], unit: m, why: "paper Table 5: fixed target"}
circle:
  episodes:        {value: 100, unit: "1", why: "paper Table 6: 100 episodes"}
  distance_range:  {value: [4.5, 6.5], unit: m, why: "decision: same target distances as the benchmark"}
  bearing_range:   {value: [-30.0, 30.0], unit: deg, why: "decision: targets ahead, so the obstacle sits in the swimming direction"}
  radius_range:    {value: [0.25, 0.50], unit: m, why: "paper 3.3: circle radius 0.25-0.50 m"}
  path_fraction_range: {value: [0.35, 0.65], unit: "1", why: "decision (placement rule): centre on the start-target segment between 35 % and 65 % of the way"}
  lateral_offset_range: {value: [-0.25, 0.25], unit: m, why: "decision (placement rule): centre within 0.25 m of the straight path, so it blocks it"}
rect:
  trials:          {value: 12, unit: "1", why: "paper Table 7: 12 trials per scenario"}
  target:          {value: [5.5, 0.0], unit: m, why: "decision: the random-start target; bar positions are fractions of this distance"}
  # (s1, s2, gap, w, h): bar centres at s1, s2 of the start-target distance; w along, h across the path
  scenarios:       {value: [[0.50, 0.60, 0.70, 0.30, 1.60], [0.50, 0.65, 0.70, 0.30, 1.60], [0.50, 0.60, 0.90, 0.30, 1.60], [0.50, 0.65, 0.90, 0.30, 1.60], [0.60, 0.70, 0.70, 0.30, 1.60], [0.60, 0.75, 0.70, 0.30, 1.60], [0.60, 0.70, 0.90, 0.30, 1.60], [0.60, 0.75, 0.90, 0.30, 1.60]], unit: "1, 1, m, m, m", why: "paper Table 7"}
  opening_offset_range: {value: [-0.3, 0.3], unit: m, why: "decision: per trial the opening shifts sideways, so the fish must steer through it (SPEC 6 reading)"}
  heading_range:   {value: [-10.0, 10.0], unit: deg, why: "decision: per-trial initial heading jitter"}
station:
  episodes:        {value: 100, unit: "1", why: "paper Tables 8-9: 100 episodes per current"}
metrics:
  saturation_fraction: {value: 0.95, unit: "1", why: "decision: a joint counts as saturated at >= 95 % of its limit"}
  sine_r2_threshold:   {value: 0.8, unit: "1", why: "decision: an episode's joint motion is biomimetic when both joints' sine-fit R^2 >= 0.8"}
  bootstrap_resamples: {value: 10000, unit: "1", why: "decision: paired bootstrap resamples for 95 % CIs"}
  station_success_stay_ratio: {value: 0.8, unit: "1", why: "decision: a station-keeping episode counts as a success when the fish is inside the station >= 80 % of the time (the paper reports only the stay ratio)"}
bars:
  # what the shipped policies must meet (test/test_shipped_policies.py checks them on today's model) and
  # what the report judges by; decisions of this project's, each against the paper where it has a figure
  target_success:         {value: 0.99, unit: "1", why: "decision: the shipped TD3-CPG reaches >= 99 % of the target benchmark's targets on the report's seed (paper Table 2: 100 %; one miss in 100 allowed)"}
  target_success_fresh:   {value: 0.97, unit: "1", why: "decision: and >= 97 % on a fresh protocol seed (another draw of targets)"}
  arrival_tolerance:      {value: 0.05, unit: "1", why: "decision: the mean arrival within 5 % of the paper's Table 2 (14.76 s for TD3-CPG)"}
  stretch_tolerance:      {value: 0.03, unit: "1", why: "decision: the mean path stretch within 3 % of Table 2's"}
  energy_tolerance:       {value: 0.10, unit: "1", why: "decision: the mean energy proxy within 10 % of Table 2's (a proxy of a model other than the paper's: looser)"}
  target_current_success: {value: 0.95, unit: "1", why: "decision: a policy trained in currents reaches >= 95 % of target-current's targets, each seed"}
  circle_success:         {value: 0.98, unit: "1", why: "decision: the obstacle policy passes >= 98 % of the circle episodes (paper Table 6: 98 %)"}
  circle_collisions:      {value: 0.02, unit: "1", why: "decision: and collides in <= 2 % of them"}
  circle_com_clearance:   {value: 0.45, unit: m, why: "decision: mean minimum clearance of the centre of mass >= 0.45 m (the hull, which decides collisions, is closer by at least the half width)"}
  rect_success:           {value: 0.92, unit: "1", why: "decision: the obstacle policy passes >= 92 % of the rectangle trials (paper Table 7: 88 of 96)"}
  stay_ratio_constant:    {value: 0.90, unit: "1", why: "decision: the station policy's mean stay ratio in the constant current >= 90 % (paper Table 9: 87.57 %)"}
  stay_ratio_gust:        {value: 0.97, unit: "1", why: "decision: and in the gust >= 97 % (paper Table 9: 96.88 %)"}
  solved:                 {value: 0.995, unit: "1", why: "decision: the report says a controller reaches every target at a success rate of >= 99.5 %"}
  significance:           {value: 0.05, unit: "1", why: "decision: the significance level of the report's McNemar statements"}
  task_training_s:        {value: 180.0, unit: s, why: "decision: every seed of every task trained to its validation bar within 3 min on this 2-core machine"}
  station_margin_constant: {value: 0.97, unit: "1", why: "decision (the training-speed issue): each seed's station policy keeps the fish in station >= 97 % of the time in the constant current on a protocol seed it never saw, a margin above the shipped bar"}
  station_margin_gust:    {value: 0.99, unit: "1", why: "decision (the training-speed issue): and >= 99 % in the gust"}
