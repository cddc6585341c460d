# 11-beam range sensor (paper 3.3): beams evenly over 180 deg ahead of the nose, exact ray casting.
range_sensor:
  beams:        {value: 11,    unit: "1",  why: "paper 3.3: 11 beams"}
  field_of_view: {value: 180.0, unit: deg, why: "paper 3.3: 180 deg coverage, centred on the heading"}
  max_range:    {value: 4.0,   unit: m,   why: "paper 3.3: 4.0 m detection range"}
  noise_std:    {value: 0.02,  unit: m,   why: "decision: additive Gaussian range noise (paper: 'with sensor noise', value not given)"}
  mount_forward: {value: 0.07, unit: m,   why: "decision: the sensor sits on the nose, half a body length ahead of the CoM"}
